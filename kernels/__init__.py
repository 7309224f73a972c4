"""Kernel sources: Warp kernel modules (``warp_*.py``) and OpenCL programs (``*.cl``).

Installed as ``bbme.kernels``; OpenCL sources are read through
:mod:`importlib.resources`, so they work from a wheel as from a checkout.
"""
