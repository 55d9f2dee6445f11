#!/bin/bash
# the rest of pipeline.sh after the rule's evaluations of seeds 0-2 (seeds 3 and 4 left out for time)
set -u
R=/work/main/runs/o33
PY=/work/main/.venv/bin/python
cd /tmp/o33
log() { echo "$(date +%H:%M:%S) $*" >> $R/pipeline.log; }
RULE=$($PY - <<'PYEOF'
import json
m = {}
for k in ("best", "agent"):
    v = [json.load(open(f"/work/main/runs/o33/rule/ours-s{s}-{k}/results.json"))["policies"][0]["mean_return"] for s in range(3)]
    m[k] = sum(v) / len(v)
    print(k, [round(x, 2) for x in v], round(m[k], 3), file=open("/work/main/runs/o33/rule/means.txt", "a"))
print("best" if m["best"] > m["agent"] else "agent")
PYEOF
)
log "rule (seeds 0-2): $RULE"
for s in 0 1 2 3 4; do
  $PY -m berryrl eval --agent $R/agents/ours-s$s/$RULE.pt --policies agent --detector $R/det-yolov2/best.pt --oracle-size 320 \
      --render-size 320 --plants test --episodes 100 --quiet --out $R/test/ours-s$s > $R/test-ours-s$s.log 2>&1
  log "test seed $s"
done
while [ ! -f $R/test/baselines/results.json ]; do sleep 10; done
$PY -m berryrl stats --baselines $R/test/baselines --row "ours=$R/test/ours-s*" --out $R/test/stats > $R/test-stats.md 2>&1
log "done"
