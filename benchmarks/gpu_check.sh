#!/usr/bin/env bash
# The GPU path on a machine with one CUDA GPU (none has been lent to this project yet): the paper-scale efficiency
# table on the GPU (fp32, then bf16) and a short paper-scale act_lam pretrain with bf16, written into BENCHMARKS.md
# (the efficiency sections by `zoo bench`, the pretrain's numbers appended below them). About 10 minutes on an H100.
#   bash benchmarks/gpu_check.sh            # from the project folder, after `make setup` with a CUDA build of torch
set -euo pipefail
cd "$(dirname "$0")/.."
ZOO=${ZOO:-.venv/bin/zoo}
PY=${PY:-.venv/bin/python}
"$PY" -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'no CUDA device visible to torch')"
"$ZOO" bench efficiency --scale paper --device cuda --rounds 5 --warmup 2
"$ZOO" bench efficiency --scale paper --device cuda --rounds 5 --warmup 2 --bf16
export ZOO_HOME=${ZOO_HOME:-$(mktemp -d)}   # its own store and caches: nothing of the project's is touched
start=$(date +%s)
"$ZOO" train preset=act_lam scale=paper device=cuda train.bf16=true train.steps=200 train.val_every=100 \
    train.ckpt_every=100 data.episodes=200 "eval.metrics=[probe]" eval.windows=500 | tee "$ZOO_HOME/pretrain.log"
seconds=$(( $(date +%s) - start ))
{
  echo
  echo "## GPU pretrain: act_lam at the paper scale, bf16, 200 steps ($(date -u +%Y-%m-%d), commit $(git rev-parse --short HEAD))"
  echo
  echo "Machine: $("$PY" -c 'import torch; print(torch.cuda.get_device_name(0))'), torch $("$PY" -c 'import torch; print(torch.__version__)')."
  echo "Wall time ${seconds} s, data generation and DINOv2-free patch features included. Final metrics:"
  echo
  echo '```'
  grep -E "^  (probe|val)/" "$ZOO_HOME/pretrain.log" || true
  echo '```'
} >> BENCHMARKS.md
echo "BENCHMARKS.md updated (store: $ZOO_HOME/mlruns)"
