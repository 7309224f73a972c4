"""Benchmark configurations, targets and the GPU bound model as data (``*.json``), read by :mod:`bbme.benchmark.specs`.

Installed as ``bbme.benchspecs``, so that ``bbme bench`` finds them from a wheel as from a checkout.
"""
