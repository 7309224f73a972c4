#!/usr/bin/env bash
# The GPU pass, on a machine with an NVIDIA GPU and bbme's dependencies importable
# (warp-lang, pyopencl, numpy, opencv, tabulate, pytest, hypothesis; ../shared/tools/gpu-bundle.sh):
#
#   bash bench/gpu_run.sh [tests|bench|all]     (default all; tests and bench each take about 5 minutes,
#                                                so on a machine with a 10-minute limit a command, run them apart)
#
# Installs bbme from this tree (no dependencies fetched), records the machine, runs the
# conformance suite on every backend usable there but the OpenCL CPU devices (the GPU ones included) and the GPU
# benchmarks: every GPU engine at the paper setting and 1080p, one stream from host frames
# (the whole detector, both presets, with and without the maps), frames preloaded on the device,
# 64 streams a call from host and device frames, three interleaved rounds (about 5 minutes),
# beside StereoBM, the same SAD search in OpenCV and DIS on the host's cores. Everything goes under
# $OUT (default ./gpu-out): machine.txt, conformance.txt, bench-gpu.{json,md}, bench.txt, and
# summary.txt, the short table printed last (bench/gpu_summary.py).
set -uo pipefail
what=${1:-all}
source "$(dirname "$0")/gpu_setup.sh"
record_machine warp pyopencl setuptools

status=0
if [ "$what" = tests ] || [ "$what" = all ]; then
  # The host's OpenCL CPU devices (PoCL, one or two platforms) are the CPU machine's CI's to test: run
  # through the suite as well, they take it past a 10-minute command.
  cpu_opencl=$(python3 -c "import bbme; from bbme.backends import get_backend; print(' and '.join(
    f'not {n}' for n in bbme.backends() if n.startswith('opencl:') and get_backend(n).kind == 'cpu'))")
  python3 -m pytest -q -p no:cacheprovider ${cpu_opencl:+-k "$cpu_opencl"} tests/test_conformance.py \
    tests/test_conformance_confidence.py tests/test_conformance_registration.py \
    tests/test_warp_backend.py 2>&1 | tee "$OUT/conformance.txt"
  status=${PIPESTATUS[0]}
fi
if [ "$what" = bench ] || [ "$what" = all ]; then
  gpus=$(python3 -c "import bbme; from bbme.backends import get_backend; print(','.join(n for n in bbme.backends() if get_backend(n).kind == 'gpu' and get_backend(n).name == n))")
  if [ -z "$gpus" ]; then
    echo "gpu_run.sh: no GPU backend can run here (see $OUT/machine.txt)" >&2
    exit 1
  fi
  bbme bench --configs paper,1080p --backends "$gpus,opencv-stereobm,opencv-sad,opencv-dis" --batch 64 --seconds 0.4 \
    --repeat 3 --json "$OUT/bench-gpu.json" --markdown "$OUT/bench-gpu.md" 2>&1 | tee "$OUT/bench.txt"
  [ "${PIPESTATUS[0]}" = 0 ] || status=1
  python3 bench/gpu_summary.py "$OUT/bench-gpu.json" | tee "$OUT/summary.txt"
fi
exit "$status"
