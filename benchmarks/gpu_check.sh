#!/usr/bin/env bash
# The paper preset's device check, for a lent CUDA machine: a fresh venv from environment.txt
# (nothing else installed), then benchmarks/gpu_check.py. Under five minutes; prints figures, records nothing.
#   bash benchmarks/gpu_check.sh            (log: $OUT/gpu_check.log when $OUT is set)
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null || PYTHON=python3
LOG=${OUT:-.}/gpu_check.log
{
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv || true
  "$PYTHON" -m venv .gpu-venv
  . .gpu-venv/bin/activate
  python -m pip install --quiet --upgrade pip
  python -m pip install --quiet -r environment.txt
  python -c "import torch; print('torch', torch.__version__, 'cuda', torch.version.cuda, 'available', torch.cuda.is_available())"
  export MUJOCO_GL=${MUJOCO_GL:-egl}
  export COPYCAT_CACHE=${COPYCAT_CACHE:-$PWD/.cache/gpu-check}
  python benchmarks/gpu_check.py "$@"
} 2>&1 | tee "$LOG"
