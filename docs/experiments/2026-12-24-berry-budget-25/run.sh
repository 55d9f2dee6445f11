#!/bin/bash
# Resumable: RUN is the reproduce-cpu-five-seeds run folder (its detector/best.pt and agents/ours-s*).
set -e
RUN=${RUN:?set RUN to the reproduce-cpu-five-seeds run folder}; OUT=${OUT:-rl-budget}
mkdir -p "$OUT" && cd "$OUT"
export LP_NUM_THREADS=2
log() { echo "$(date -u +%FT%TZ) $*" >> run.log; }
DET=$RUN/detector/best.pt
VAL="--policies agent --detector $DET --oracle-size 320 --plants validation --first-plant 30 --episodes 50 --render-size 320 --trajectories 0 --quiet"
for s in 0 1 2 3 4; do
  a=agents/ours25-s$s
  if [ ! -f $a/.done ]; then
    rm -rf $a
    log start $a
    berryrl train --detector $DET --oracle-size 320 --preset berry --steps 400000 --warmup 2000 --max-minutes 25 \
      --checkpoint-every 2500 --seed $s --out $a --quiet
    touch $a/.done; log done $a
  fi
  [ -f val/B-s$s/results.json ] || { berryrl eval --agent $a/best.pt $VAL --out val/B-s$s; log val B-s$s; }
  [ -f val/A-s$s/results.json ] || { berryrl eval --agent $RUN/agents/ours-s$s/best.pt $VAL --out val/A-s$s; log val A-s$s; }
done
berryrl stats --row "A=val/A-s*" --row "B=val/B-s*" --versus A --out stats
log stats
