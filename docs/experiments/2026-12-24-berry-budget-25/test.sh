#!/bin/bash
# The final-test stage of RULE.txt, run after run.sh: only when the rule chose B (the lower end of the 95 %
# interval of B - A, mean return on validation plants 30-79, above 0). Resumable. RUN and OUT as for run.sh.
set -e
RUN=${RUN:?set RUN to the reproduce-cpu-five-seeds run folder}; OUT=${OUT:-rl-budget}
cd "$OUT"
export LP_NUM_THREADS=2
log() { echo "$(date -u +%FT%TZ) $*" >> run.log; }
lo=$(python -c "
import csv
r = [x for x in csv.DictReader(open('stats/improvement.csv')) if x['row'] == 'B' and x['versus'] == 'A' and x['metric'] == 'return']
print(r[0]['difference_lo'])")
python -c "import sys; sys.exit(0 if float('$lo') > 0 else 1)" || { echo "the rule keeps A (B - A lower end $lo): no final-test run"; exit 0; }
log "rule: B chosen (B - A lower end $lo)"
for s in 0 1 2 3 4; do
  [ -f test/ours25-s$s/results.json ] || { berryrl eval --agent agents/ours25-s$s/best.pt --policies agent,hybrid \
    --detector $RUN/detector/best.pt --oracle-size 320 --plants test --episodes 100 --render-size 320 --quiet \
    --out test/ours25-s$s; log test ours25-s$s; }
done
for p in agent hybrid; do
  berryrl stats --policy $p --baselines $RUN/eval/baselines-detector \
    --row "paper agent=$RUN/eval/paper-s*-detector" --row "ours 8 min=$RUN/eval/ours-s*-detector" \
    --row "ours 25 min=test/ours25-s*" --out test-stats-$p
done
berryrl stats --row "ours 8 min=$RUN/eval/ours-s*-detector" --row "ours 25 min=test/ours25-s*" \
  --versus "ours 8 min" --out test-stats-25-vs-8
log test-stats
