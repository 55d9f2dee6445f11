#!/usr/bin/env bash
# Every command of the record 2026-12-25-field-white-berries, in the order run (2 cores, gl). datasets/field
# is the field photos imported as in field-photos; runs/labels-completed is field-labels-completed's folder.
set -euo pipefail
D=docs/experiments/2026-12-25-field-white-berries
python -c "from berryrl.reproduce import simd; print(simd.level())" > $D/simd.txt
berrydata collect --recipe $D/field-white.toml --out datasets/field-white --quiet
sha256sum datasets/field-white/dataset.json > $D/dataset-sha256.txt
berrydet train datasets/field-white --out runs/det-field-white --seed 0 --precision fp32 --quiet
r=runs/det-field-white
berrydet eval $r/best.pt datasets/field --split val --img 512 --tta --out $r/eval-field-val-512-tta
python $D/choose.py $r/eval-field-val-512-tta/metrics.json | tee $D/choice.txt
# The test photos, once each (RULE.txt), whatever the choice
berrydet eval $r/best.pt datasets/field --split test --img 512 --tta --out $r/eval-field-test-512-tta --unmatched 24
berrydet eval $r/best.pt datasets/field --split test --img 416 --out $r/eval-field-test-416
for s in R RT; do
    berrydet eval $r/best.pt runs/labels-completed/field-$s --split test --img 512 --tta --out $r/eval-field-test-512-tta-$s
done
python docs/experiments/2026-12-18-field-rows/keep.py $r det-field-white eval-field-val-512-tta=field-val-512-tta \
    eval-field-test-512-tta=field-test-512-tta eval-field-test-416=field-test-416 \
    eval-field-test-512-tta-R=field-test-512-tta-R eval-field-test-512-tta-RT=field-test-512-tta-RT --into $D
python $D/table.py | tee $D/table.txt
