#!/bin/bash
# Every command of the record, in the order run, from a folder OUT on 2 cores (AMD EPYC, Zen 3, no AMX),
# alone on the machine for the trainings; A's seeds 3 and 4 are sb3-peers-truth's agents/berry-s3, -s4
# (copied into OUT/agents as A-s3, A-s4 with their checkpoints).
set -e
OUT=${OUT:-/tmp/pre-tanh}
mkdir -p "$OUT" && cd "$OUT"
export LP_NUM_THREADS=2
log() { echo "$(date -u +%FT%TZ) $*" >> run.log; }
TRAIN="--oracle truth --render-size 320 --preset berry --steps 400000 --warmup 2000 --max-minutes 8 --checkpoint-every 2500 --validate-episodes 30 --quiet"
train() {  # arm seed flags...
  local arm=$1 s=$2; shift 2
  if [ ! -f agents/$arm-s$s/best.pt ] || [ ! -f agents/$arm-s$s/.done ]; then
    rm -rf agents/$arm-s$s
    python -m berryrl train $TRAIN --seed $s "$@" --out agents/$arm-s$s
    touch agents/$arm-s$s/.done; log $arm-s$s
  fi
}
log start
for s in 0 1 2; do train A $s; train B $s --pre-tanh-l2 0.001; done
for s in 3 4; do train B $s --pre-tanh-l2 0.001; done
for arm in A B; do for s in 0 1 2 3 4; do
  [ -f val/$arm-s$s/results.json ] || { python -m berryrl eval --agent agents/$arm-s$s/best.pt --policies agent \
    --oracle truth --plants validation --first-plant 30 --episodes 50 --render-size 320 --trajectories 0 --quiet \
    --out val/$arm-s$s; log val $arm-s$s; }
done; done
python -m berryrl stats --row "A=val/A-s*" --row "B=val/B-s*" --versus A --out stats
log done
