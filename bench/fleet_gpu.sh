#!/usr/bin/env bash
# The multi-GPU pass of the fleet (docs/FLEET.md), on a machine with one or more NVIDIA GPUs and bbme's
# dependencies importable (as for bench/gpu_run.sh; Ray is not needed):
#
#   bash bench/fleet_gpu.sh            (CUDA_VISIBLE_DEVICES limits the GPUs used, as for any CUDA program)
#
# Records the machine, runs the conformance suite on every GPU backend there (each warp:cuda:N and
# opencl:P:D is a parameter of its own; the CPU ones are bench/gpu_run.sh's, and over a GPU host's many
# cores they alone outlast a 10-minute call) and the device tests, then bench/fleet.py's GPU figures:
# `bbme batch`'s local engine over 1, 2 and all GPUs (one and two workers per GPU) and MultiDeviceBatch
# over 1, 2 and all GPUs. Everything is written under $OUT (default ./gpu-out); commit fleet-gpu.md and
# fleet-gpu.json as bench/results/DATE-CARDxCOUNT-fleet.{md,json}.
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
{
  date -u
  nvidia-smi --query-gpu=index,name,memory.total,driver_version --format=csv
  echo "CUDA_VISIBLE_DEVICES=${CUDA_VISIBLE_DEVICES:-<unset>}"
  python3 -c "import bbme; from bbme.devices import visible_gpus; print('backends:', bbme.backends()); print('GPUs used:', visible_gpus())"
} 2>&1 | tee "$OUT/machine.txt"

status=0
gpus=$(python3 -c "import bbme; from bbme.backends import get_backend; print(' or '.join(n for n in bbme.backends() if get_backend(n).kind == 'gpu' and get_backend(n).name == n))")
if [ -n "$gpus" ]; then
  python3 -m pytest -q -p no:cacheprovider tests/test_conformance.py -k "$gpus" 2>&1 | tee "$OUT/conformance.txt"
  [ "${PIPESTATUS[0]}" = 0 ] || status=1
else
  echo "no GPU backend here: the conformance suite is left to the CI" | tee "$OUT/conformance.txt"
fi
python3 -m pytest -q -p no:cacheprovider tests/test_devices.py 2>&1 | tee -a "$OUT/conformance.txt"
[ "${PIPESTATUS[0]}" = 0 ] || status=1
python3 bench/fleet.py gpu --json "$OUT/fleet-gpu.json" --markdown "$OUT/fleet-gpu.md" 2>&1 | tee "$OUT/fleet.txt"
[ "${PIPESTATUS[0]}" = 0 ] || status=1
exit "$status"
