#!/usr/bin/env bash
# Frame paths on a GPU machine with bbme's dependencies importable (warp-lang, pyopencl, numpy, opencv,
# pytest, hypothesis; CuPy, PyTorch with CUDA and Numba where the image has them):
#
#   bash bench/gpu_frames.sh [tests|bench|all]     (default all; a few minutes on an H100)
#
# Installs bbme from this tree (no dependencies fetched), records the machine, runs the frame tests
# (CUDA arrays from Warp, CuPy, PyTorch and Numba on every Warp CUDA backend, pyopencl arrays on every
# OpenCL device, DLPack host arrays and submit/collect on every backend), then times device frames,
# host frames synchronous and pipelined (p50/p99 latency beside frames/s) and the copy bandwidths,
# printing a table last. Everything is written under $OUT (default ./gpu-out): machine.txt,
# frames-tests.txt, gpu-frames.json, gpu-frames.txt.
set -uo pipefail
what=${1:-all}
source "$(dirname "$0")/gpu_setup.sh"
record_machine warp pyopencl cupy torch numba PyNvVideoCodec

status=0
if [ "$what" = tests ] || [ "$what" = all ]; then
  python3 -m pytest -q -p no:cacheprovider -rs tests/test_gpu_frames.py tests/test_frames.py \
    tests/test_opencl_frames.py tests/test_pipelined.py tests/test_nvdec.py 2>&1 | tee "$OUT/frames-tests.txt"
  status=${PIPESTATUS[0]}
fi
if [ "$what" = bench ] || [ "$what" = all ]; then
  python3 bench/gpu_frames.py --json "$OUT/gpu-frames.json" 2>&1 | tee "$OUT/gpu-frames.txt"
  [ "${PIPESTATUS[0]}" = 0 ] || status=1
fi
exit "$status"
