#!/bin/bash
# issue 33 first measurements: oracle candidates on validation plants, 5 seeds of preset berry,
# the checkpoint rule on held-out validation plants, final-test evaluation, rliable statistics.
# run from a checkout of the code (cwd), outputs in $R
set -u
R=/work/main/runs/o33
PY=/work/main/.venv/bin/python
DATA=/work/main/datasets/paper
cd /tmp/o33
log() { echo "$(date +%H:%M:%S) $*" >> $R/pipeline.log; }
while kill -0 3894 2>/dev/null; do sleep 20; done
log "detector done"
A=$R/det-yolov2/best.pt
B=/work/main/runs/abl34/s8-12ep/best.pt
# b: oracle candidates, baselines on the first 30 validation plants
for c in "yolov2-320 $A 320" "s8-320 $B 320"; do
  set -- $c
  t0=$(date +%s)
  $PY -m berryrl eval --detector $2 --oracle-size $3 --render-size $3 --plants validation --episodes 30 \
      --trajectories 0 --quiet --out $R/oracle/$1 > $R/oracle/$1.log 2>&1 || mkdir -p $R/oracle
  log "oracle $1 $(( $(date +%s) - t0 )) s"
done
CHOICE=$($PY - <<'PYEOF'
import json
best = None
for name in ("yolov2-320", "s8-320"):
    rows = json.load(open(f"/work/main/runs/o33/oracle/{name}/results.json"))["policies"]
    tp = sum(r["views_both_reward"] for r in rows); fp = sum(r["views_false_reward"] for r in rows)
    fn = sum(r["views_missed_reward"] for r in rows)
    f1 = 2 * tp / (2 * tp + fp + fn)
    print(name, round(f1, 4), file=open("/work/main/runs/o33/oracle/f1.txt", "a"))
    if best is None or f1 > best[1]:
        best = (name, f1)
print(best[0])
PYEOF
)
log "oracle chosen: $CHOICE"
case $CHOICE in yolov2-320) DET=$A; S=320;; s8-320) DET=$B; S=320;; s8-416) DET=$B; S=416;; esac
# d: five seeds of preset berry, the cpu scale's 8-minute budget, best.pt on 30 validation plants
for s in 0 1 2 3 4; do
  $PY -m berryrl train --detector $DET --oracle-size $S --preset berry --steps 400000 --warmup 2000 --max-minutes 8 \
      --checkpoint-every 2500 --validate-episodes 30 --seed $s --out $R/agents/ours-s$s --quiet > $R/agents-ours-s$s.log 2>&1
  log "trained seed $s: $(tail -c 300 $R/agents-ours-s$s.log | tr '\n' ' ')"
done
# e: the checkpoint rule: best.pt and agent.pt on validation plants 30..129 (best.pt was chosen on 0..29)
for s in 0 1 2 3 4; do
  for k in best agent; do
    $PY -m berryrl eval --agent $R/agents/ours-s$s/$k.pt --policies agent --detector $DET --oracle-size $S --render-size $S \
        --plants validation --first-plant 30 --episodes 50 --trajectories 0 --quiet --out $R/rule/ours-s$s-$k > $R/rule/ours-s$s-$k.log 2>&1 || mkdir -p $R/rule
    log "rule seed $s $k"
  done
done
RULE=$($PY - <<'PYEOF'
import json
m = {}
for k in ("best", "agent"):
    v = [json.load(open(f"/work/main/runs/o33/rule/ours-s{s}-{k}/results.json"))["policies"][0]["mean_return"] for s in range(5)]
    m[k] = sum(v) / len(v)
    print(k, [round(x, 2) for x in v], round(m[k], 3), file=open("/work/main/runs/o33/rule/means.txt", "a"))
print("best" if m["best"] > m["agent"] else "agent")
PYEOF
)
log "rule: $RULE"
# f: the final-test plants, once: baselines and each seed's rule checkpoint (agent and hybrid)
while [ ! -f $R/test/baselines/results.json ]; do sleep 10; done  # started beside the rule's evaluations
log "test baselines"
for s in 0 1 2 3 4; do
  $PY -m berryrl eval --agent $R/agents/ours-s$s/$RULE.pt --policies agent --detector $DET --oracle-size $S \
      --render-size $S --plants test --episodes 100 --quiet --out $R/test/ours-s$s > $R/test-ours-s$s.log 2>&1
  log "test seed $s"
done
$PY -m berryrl stats --baselines $R/test/baselines --row "ours=$R/test/ours-s*" --out $R/test/stats > $R/test-stats.md 2>&1
log "done"
