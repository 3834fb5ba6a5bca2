#!/usr/bin/env bash
# MuJoCo Warp on one GPU, in under 8 minutes: raw, environment and training steps/s for every
# body and the assistive pair at 1k, 4k and 8k worlds (ratios to raw MuJoCo Warp, same run),
# then the MuJoCo C figures at 64 environments on the same machine's CPU cores as the baseline.
# Needs `pip install -e ".[gpu]"` and a CUDA build of PyTorch; writes CSVs and a log to $OUT.
#
#   OUT=bench-gpu bash benchmarks/gpu.sh
set -uo pipefail
OUT=${OUT:-bench-gpu}
mkdir -p "$OUT"
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; nproc; date -u; } > "$OUT/machine.txt" 2>&1
python -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'no CUDA GPU visible to PyTorch')" || exit 1

# Kernels compile on first use (cached in ~/.cache/warp); the per-body limits leave room for it.
for body in legs22 myolegs myofullbody bimanual pair; do
  timeout 80 biomimic bench --backend mujoco_warp --device cuda --bodies "$body" --batch-sizes 1024 4096 8192 \
    --seconds 3 --rounds 2 --out "$OUT/warp_$body.csv" 2>&1 | tee -a "$OUT/bench.log" \
    || echo "$body: stopped (time limit or error), see bench.log" | tee -a "$OUT/bench.log"
done
timeout 60 biomimic bench --bodies legs22 myofullbody --batch-sizes 64 --seconds 4 --rounds 2 \
  --out "$OUT/cpu.csv" 2>&1 | tee -a "$OUT/bench.log"
