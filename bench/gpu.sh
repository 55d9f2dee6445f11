#!/bin/bash
# GPU figures in one run of about 10 minutes on a machine with a CUDA GPU (not a test). Prints the card,
# then, each step under its own time limit so that one slow step cannot take the others' time:
#   1. the gl renderer on the GPU's EGL device: bench/collect.py's throughput and bare frame time (gl only);
#   2. the paper recipe collected with gl (its 7000 images; wall time);
#   3. berrydet's oracle and training images/s on the GPU (bench/detector.py, fp32 and fp16 autocast);
#   4. the paper recipe's training time at the default config (berrydet train, 12 epochs; results.csv's train_s);
#   5. bench/ddp.py --device cuda: one process against one per GPU (skipped with a single GPU).
#
#     bash bench/gpu.sh [OUT]          # OUT: where figures and logs go (default: $OUT, else runs/gpu)
#     BERRY_GPU_SMOKE=1 bash bench/gpu.sh /tmp/g   # the same steps at toy sizes (any machine, a minute)
#
# Needs the project installed (pip install -e .); nothing is downloaded.
set -u
OUT_DIR=${1:-${OUT:-runs/gpu}}
mkdir -p "$OUT_DIR"
PY=${PYTHON:-python}
SMOKE=${BERRY_GPU_SMOKE:-0}
log() { echo "[$(date +%H:%M:%S)] $*" | tee -a "$OUT_DIR/gpu.txt"; }
step() {  # step SECONDS NAME command...: run under a limit, its output to NAME.txt, its wall time logged
  local limit=$1 name=$2; shift 2
  local t0=$(date +%s.%N)
  timeout "$limit" "$@" > "$OUT_DIR/$name.txt" 2>&1
  local rc=$? t1=$(date +%s.%N)
  log "$name: exit $rc, $(awk "BEGIN{printf \"%.1f\", $t1 - $t0}") s wall (limit $limit s)"
  tail -n 25 "$OUT_DIR/$name.txt"
}

log "berry GPU figures into $OUT_DIR (smoke: $SMOKE)"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 | tee -a "$OUT_DIR/gpu.txt"
$PY -c "import torch; print('torch', torch.__version__, 'cuda', torch.version.cuda, torch.cuda.is_available() and torch.cuda.get_device_name(0))" \
    | tee -a "$OUT_DIR/gpu.txt"
NGPU=$($PY -c "import torch; print(torch.cuda.device_count())")

if [ "$SMOKE" = 1 ]; then
  RECIPE_ARGS=(--recipe paper --plants 2 --views 4 --image-size 128)
  COLLECT_BENCH=(--plants 2 --views 4 --image-size 128)
  DET_BENCH=(--img 128 --repeats 3)
  TRAIN_ARGS=(--epochs 1 --img 128)
else
  RECIPE_ARGS=(--recipe paper)
  COLLECT_BENCH=()
  DET_BENCH=(--repeats 20)
  TRAIN_ARGS=()
fi

step 120 collect_bench $PY bench/collect.py --renderers gl "${COLLECT_BENCH[@]}"
DATA="$OUT_DIR/paper"
rm -rf "$DATA"
step 150 collect_paper $PY -m berrydata collect "${RECIPE_ARGS[@]}" --renderer gl --workers "$(nproc)" --out "$DATA"
step 90 detector_bench $PY bench/detector.py --models yolov2-tiny-s8:0.5,yolov2-tiny:0.5 --no-onnx "${DET_BENCH[@]}"
step 300 train_paper $PY -m berrydet train "$DATA" --workers "$(( $(nproc) - 1 ))" --quiet --out "$OUT_DIR/det" "${TRAIN_ARGS[@]}"
if [ -f "$OUT_DIR/det/results.csv" ]; then
  $PY - "$OUT_DIR/det/results.csv" <<'EOF' | tee -a "$OUT_DIR/gpu.txt"
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
s = sum(float(r["train_s"]) for r in rows)
print(f"paper recipe, default config: {len(rows)} epochs, {s / 60:.2f} min of training steps, "
      f"median {sorted(float(r['img_s']) for r in rows)[len(rows) // 2]:.1f} img/s, last val AP {float(rows[-1]['val_AP']):.3f}")
EOF
fi
if [ "$NGPU" -ge 2 ]; then
  step 150 ddp_bench $PY bench/ddp.py "$DATA" --device cuda --nproc "$NGPU" --repeats 1 --workers 4
else
  log "ddp_bench: skipped ($NGPU GPU: data-parallel needs two)"
fi
log "done"
