#!/bin/bash
# Every command of the record 2026-12-24-field-default-seeds, in the order run (2 cores, gl), from the
# repository root, with datasets/field and datasets/field-recipe made as record field-default-config's
# run.sh makes them (the same photos' import, the same collection: dataset.json's SHA-256 f49aab06…).
set -e
D=docs/experiments/2026-12-24-field-default-seeds
keep() { python docs/experiments/2026-12-18-field-rows/keep.py "$@" --into $D; }
sha256sum datasets/field-recipe/dataset.json                           # f49aab06d60a4edd…
berrydet train datasets/field-recipe --out runs/det-field-s8-seed1 --seed 1     # after RULE.txt
r=runs/det-field-s8-seed1
for img in 416 512 608; do                                             # for information (RULE.txt)
    berrydet eval $r/best.pt datasets/field --split val --img $img --out $r/eval-field-val-$img
    berrydet eval $r/best.pt datasets/field --split val --img $img --tta --out $r/eval-field-val-$img-tta
done
# The test photos, once each (RULE.txt): the configuration's setting, and the figure every field detector has
berrydet eval $r/best.pt datasets/field --split test --img 512 --tta --out $r/eval-field-test-512-tta --unmatched 24
berrydet eval $r/best.pt datasets/field --split test --img 416 --out $r/eval-field-test-416
keep $r det-field-s8-seed1 eval-field-val-416=field-val-416 eval-field-val-416-tta=field-val-416-tta \
    eval-field-val-512=field-val-512 eval-field-val-512-tta=field-val-512-tta eval-field-val-608=field-val-608 \
    eval-field-val-608-tta=field-val-608-tta eval-field-test-416=field-test-416 eval-field-test-512-tta=field-test-512-tta
