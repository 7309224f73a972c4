# Sourced by the GPU passes (gpu_run.sh, gpu_frames.sh, fleet_gpu.sh): the output folder, unbuffered
# Python, and bbme installed from this tree without fetching dependencies (the GPU host has no registry).
OUT=${OUT:-gpu-out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
python3 -m pip install -q --no-deps --no-build-isolation -e . >"$OUT/install.log" 2>&1 \
  || { cat "$OUT/install.log"; exit 1; }

# record_machine MODULE...: the date, the GPUs, Python's and the modules' versions and bbme's backends,
# into $OUT/machine.txt and the terminal.
record_machine() {
  {
    date -u
    nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm,pcie.link.gen.max,pcie.link.width.max \
      --format=csv
    python3 - "$@" <<'PY'
import platform, sys
import cv2, numpy
import bbme
print("python", platform.python_version(), "| numpy", numpy.__version__, "| opencv", cv2.__version__)
for mod in sys.argv[1:]:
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
}
