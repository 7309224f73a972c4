# Sourced by the GPU passes (gpu_run.sh, gpu_frames.sh, fleet_gpu.sh): the output folder, unbuffered
# Python, and bbme installed from this tree without fetching dependencies (the GPU host has no registry).
OUT=${OUT:-gpu-out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
python3 -m pip install -q --no-deps --no-build-isolation -e . >"$OUT/install.log" 2>&1 \
  || { cat "$OUT/install.log"; exit 1; }
