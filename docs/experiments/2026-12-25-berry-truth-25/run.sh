#!/bin/bash
# Resumable. RUN: the reproduce-cpu-five-seeds run folder (its detector/best.pt); B: the berry-budget-25 folder
# (its agents/ours25-sS/best.pt). Each seed: the truth-trained twin at 25 minutes, as `berryrl reproduce
# --scale cpu` trains it, alone on the machine; then the cost table's final-test evaluations, once each.
set -e
RUN=${RUN:?set RUN to the reproduce-cpu-five-seeds run folder}; B=${B:?set B to the berry-budget-25 folder}
OUT=${OUT:-rl-truth25}
mkdir -p "$OUT" && cd "$OUT"
export LP_NUM_THREADS=2
log() { echo "$(date -u +%FT%TZ) $*" >> run.log; }
TEST="--policies agent,hybrid --plants test --episodes 100 --render-size 320 --quiet"
DET="--detector $RUN/detector/best.pt --oracle-size 320"
for s in ${SEEDS:-0 1 2 3 4}; do
  a=agents/ours-truth25-s$s
  if [ ! -f $a/.done ]; then
    rm -rf $a
    log start $a
    berryrl train --oracle truth --render-size 320 --preset berry --steps 400000 --warmup 2000 --max-minutes 25 \
      --checkpoint-every 2500 --seed $s --out $a --quiet
    touch $a/.done; log done $a
  fi
  [ -f eval/ours-truth25-s$s-detector/results.json ] || { berryrl eval --agent $a/best.pt $DET $TEST \
    --out eval/ours-truth25-s$s-detector; log eval ours-truth25-s$s-detector; }
  [ -f eval/ours-truth25-s$s-truth/results.json ] || { berryrl eval --agent $a/best.pt --oracle truth $TEST \
    --out eval/ours-truth25-s$s-truth; log eval ours-truth25-s$s-truth; }
  [ -f eval/ours25-s$s-truth/results.json ] || { berryrl eval --agent $B/agents/ours25-s$s/best.pt --oracle truth $TEST \
    --out eval/ours25-s$s-truth; log eval ours25-s$s-truth; }
done
