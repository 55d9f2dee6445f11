#!/usr/bin/env bash
# Every command of the record 2026-12-25-field-labels-completed, in the order run (2 cores). datasets/field is
# the field photos imported as in field-photos; the two detectors are those of field-default-seed2's run.sh.
set -euo pipefail
D=docs/experiments/2026-12-25-field-labels-completed
W=${W:-runs/labels-completed}
python $D/candidates.py datasets/field $W --conf 0.1 \
    --detector syn=runs/det-field-s8-seed2/best.pt:512:tta \
    --detector ft30=runs/curve-field-s8-seed2/synthetic-30/best.pt:416
python $D/sheets.py datasets/field $W/candidates.json $W/sheets --min-score 0.5
# verdicts.txt: written by eye from the sheets (RULE.txt), committed before score.py ran
python $D/score.py datasets/field $W/candidates.json $D/sheets/index.json $D/verdicts.txt $W \
    --detector syn=runs/det-field-s8-seed2/best.pt:512:tta \
    --detector ft30=runs/curve-field-s8-seed2/synthetic-30/best.pt:416 | tee $D/scores.txt
