#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, AVX2, no AVX-512, no GPU; Mesa
# llvmpipe), alone on the machine, from an empty folder OUT (the record keeps its small files).
# Each agent gets the cpu scale's budget of berryrl reproduce: 8 minutes of wall clock, a 2000-step random
# warm-up, the preset berry's observation (64 px image, joints and the oracle's confidence), the truth
# oracle on 320 px renders; seeds interleaved across the three rows, each run evaluated once on the 100
# final-test plants right after its training.
set -e
R=$(cd "$(dirname "$0")/../../.." && pwd)
OUT=${OUT:-/tmp/sb3-peers}
mkdir -p "$OUT" && cd "$OUT"
export LP_NUM_THREADS=2
EVAL="--oracle truth --plants test --episodes 100 --render-size 320"
log() { echo "$(date -u +%FT%TZ) $*" >> run.log; }
log start
[ -d eval/baselines ] || { python -m berryrl eval $EVAL --quiet --out eval/baselines; log baselines; }
seed() {  # the three rows' runs of seed $1, each trained and evaluated once unless already evaluated
  local s=$1
  if [ ! -f eval/berry-s$s/results.json ]; then
    rm -rf agents/berry-s$s
    python -m berryrl train --oracle truth --render-size 320 --preset berry --steps 400000 --warmup 2000 \
      --max-minutes 8 --checkpoint-every 2500 --validate-episodes 30 --seed $s --out agents/berry-s$s --quiet
    python -m berryrl eval --agent agents/berry-s$s/best.pt --policies agent $EVAL --quiet --out eval/berry-s$s
    log berry-s$s
  fi
  for algo in td3 sac; do
    if [ ! -f eval/$algo-s$s/results.json ]; then
      rm -rf agents/$algo-s$s
      python "$R/bench/sb3_peers.py" train --algo $algo --oracle truth --render-size 320 --max-minutes 8 \
        --warmup 2000 --seed $s --out agents/$algo-s$s
      python "$R/bench/sb3_peers.py" eval agents/$algo-s$s $EVAL --out eval/$algo-s$s
      log $algo-s$s
    fi
  done
}
ROWS=(--row "berry=eval/berry-s*" --row "td3=eval/td3-s*" --row "sac=eval/sac-s*")
stats_baselines() { python -m berryrl stats "${ROWS[@]}" --baselines eval/baselines --out stats; }
stats_peers() { python -m berryrl stats "${ROWS[@]}" --versus td3,sac --out stats-peers; }
for s in 0 1 2; do seed $s; done
stats_baselines
log done
# then, by hand in OUT: the rows against each other
stats_peers

# seeds 3 and 4 (2026-12-22, RULE-SEEDS34.txt): the same commands, in an OUT holding the record's
# agents/ and eval/ folders of seeds 0-2 and the baselines (copied from the record), then the two stats
# commands above again over the five seeds of each row
for s in 3 4; do seed $s; done
stats_baselines
stats_peers
log done-5
