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

{
  date -u
  nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm,pcie.link.gen.max,pcie.link.width.max \
    --format=csv
  python3 - <<'PY'
import platform, numpy, cv2
import bbme
print("python", platform.python_version(), "| numpy", numpy.__version__, "| opencv", cv2.__version__)
for mod in ("warp", "pyopencl", "cupy", "torch", "numba", "PyNvVideoCodec"):
    try:
        m = __import__(mod)
        extra = f" (CUDA {m.version.cuda}, available {m.cuda.is_available()})" if mod == "torch" else ""
        print(mod, getattr(m, "__version__", "?") + extra)
    except Exception as exc:
        print(mod, "unavailable:", exc)
print("backends:", bbme.backends())
for name, why in bbme.unavailable().items():
    print("  unavailable", name, "-", why)
PY
} 2>&1 | tee "$OUT/machine.txt"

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
