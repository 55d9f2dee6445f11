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
# The oracle must be reproduce-cpu-five-seeds' own (its run/stages/detector.json): a remade one is checked.
# A remade oracle whose file has other bytes (trained in one go where the run's was cut and resumed)
# is named by ORACLE_SHA once its test metrics.json and pr_curve.csv are the run's byte for byte (check-oracle.sh).
ORACLE_SHA=${ORACLE_SHA:-daba2842e115ec1ad619538208c34a8c3673694539336518f42111a284f2e31f}
oracle() { echo "$ORACLE_SHA  $RUN/detector/best.pt" | sha256sum -c --quiet - \
  || { echo "$RUN/detector/best.pt is not the run's oracle (SHA-256 $ORACLE_SHA)" >&2; exit 2; }; }
for s in ${SEEDS:-0 1 2 3 4}; do
  a=agents/ours-truth25-s$s
  if [ ! -f $a/.done ]; then
    rm -rf $a
    log start $a
    berryrl train --oracle truth --render-size 320 --preset berry --steps 400000 --warmup 2000 --max-minutes 25 \
      --checkpoint-every 2500 --seed $s --out $a --quiet
    touch $a/.done; log done $a
  fi
  [ -f eval/ours-truth25-s$s-truth/results.json ] || { berryrl eval --agent $a/best.pt --oracle truth $TEST \
    --out eval/ours-truth25-s$s-truth; log eval ours-truth25-s$s-truth; }
  [ -f eval/ours-truth25-s$s-detector/results.json ] || { oracle; berryrl eval --agent $a/best.pt $DET $TEST \
    --out eval/ours-truth25-s$s-detector; log eval ours-truth25-s$s-detector; }
  # berry-budget-25 kept its agents' small files only: where its checkpoint is not on this machine, this
  # evaluation is not made (logged), and the two above still are.
  if [ -f eval/ours25-s$s-truth/results.json ]; then :
  elif [ -f $B/agents/ours25-s$s/best.pt ]; then berryrl eval --agent $B/agents/ours25-s$s/best.pt --oracle truth $TEST \
    --out eval/ours25-s$s-truth; log eval ours25-s$s-truth
  else log skipped ours25-s$s-truth: no $B/agents/ours25-s$s/best.pt; fi
done
