#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, Zen 3, no GPU; Mesa llvmpipe), alone
# on the machine, from a folder OUT holding a copy of 2026-12-20-sb3-peers-truth/eval/baselines (the record
# keeps the runs' small files). The commands of each row are those of sb3-peers-truth's run.sh.
set -e
R=$(cd "$(dirname "$0")/../../.." && pwd)
OUT=${OUT:-/tmp/sb3-peers-pre-tanh}
mkdir -p "$OUT" && cd "$OUT"
export LP_NUM_THREADS=2
EVAL="--oracle truth --plants test --episodes 100 --render-size 320"
log() { echo "$(date -u +%FT%TZ) $*" >> run.log; }
[ -d eval/baselines ] || cp -r "$R/docs/experiments/2026-12-20-sb3-peers-truth/eval/baselines" eval/
log start
seed() {  # the two rows' runs of seed $1, each trained and evaluated once unless already evaluated
  local s=$1
  if [ ! -f eval/berry-s$s/results.json ]; then
    rm -rf agents/berry-s$s
    python -m berryrl train --oracle truth --render-size 320 --preset berry --steps 400000 --warmup 2000 \
      --max-minutes 8 --checkpoint-every 2500 --validate-episodes 30 --seed $s --out agents/berry-s$s --quiet
    python -m berryrl eval --agent agents/berry-s$s/best.pt --policies agent $EVAL --quiet --out eval/berry-s$s
    log berry-s$s
  fi
  if [ ! -f eval/sac-s$s/results.json ]; then
    rm -rf agents/sac-s$s
    python "$R/bench/sb3_peers.py" train --algo sac --oracle truth --render-size 320 --max-minutes 8 \
      --warmup 2000 --seed $s --out agents/sac-s$s
    python "$R/bench/sb3_peers.py" eval agents/sac-s$s $EVAL --out eval/sac-s$s
    log sac-s$s
  fi
}
for s in 0 1 2 3 4; do seed $s; done
ROWS=(--row "berry=eval/berry-s*" --row "sac=eval/sac-s*")
python -m berryrl stats "${ROWS[@]}" --baselines eval/baselines --out stats
python -m berryrl stats "${ROWS[@]}" --versus sac --out stats-peers
log done
