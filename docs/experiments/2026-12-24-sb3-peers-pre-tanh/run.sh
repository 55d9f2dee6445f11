#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, Zen 3, no GPU; Mesa llvmpipe), alone
# on the machine, from an empty folder OUT, into which it copies 2026-12-20-sb3-peers-truth/eval/baselines (the
# record keeps the runs' small files). The commands of each row are those of sb3-peers-truth's run.sh.
# (As first run, the copy lacked its mkdir and put the baselines' three files in eval/ itself; they were
# moved into eval/baselines/ by hand during berry-s0's training, before any command read them.)
set -e
R=$(cd "$(dirname "$0")/../../.." && pwd)
OUT=${OUT:-/tmp/sb3-peers-pre-tanh}
mkdir -p "$OUT" && cd "$OUT"
export LP_NUM_THREADS=2
EVAL="--oracle truth --plants test --episodes 100 --render-size 320"
log() { echo "$(date -u +%FT%TZ) $*" >> run.log; }
[ -d eval/baselines ] || { mkdir -p eval && cp -r "$R/docs/experiments/2026-12-20-sb3-peers-truth/eval/baselines" eval/; }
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
# then, by hand in OUT: this record's SAC runs beside sb3-peers-truth's runs of the same command (two rows:
# berryrl stats counts a run by its folder's name, agents/sac-sK in both records)
python -m berryrl stats --row "sac=eval/sac-s*" \
  --row "sac-2026-12-20=$R/docs/experiments/2026-12-20-sb3-peers-truth/eval/sac-s*" --versus sac-2026-12-20 \
  --out stats-sac-both
