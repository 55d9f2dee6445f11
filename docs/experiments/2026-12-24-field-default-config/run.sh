#!/bin/bash
# Every command of the record 2026-12-24-field-default-config, in the order run (2 cores, gl), from the
# repository root, with the photos' repository (theonegareth/strawberryPicker) checked out at PHOTOS.
set -e
D=docs/experiments/2026-12-24-field-default-config
keep() { python docs/experiments/2026-12-18-field-rows/keep.py "$@" --into $D; }
berrydata import $PHOTOS/legacy/datasets/dataset_3class_backup --format yolo --map 0=ripe --partial-labels \
    --missing-labels empty --out datasets/field
berrydata collect --recipe field --out datasets/field-recipe
berrydet train datasets/field-recipe --out runs/det-field-s8            # after RULE.txt and RULE-CURVE.txt
r=runs/det-field-s8
for img in 416 512 608; do                                             # RULE.txt's six settings, validation photos
    berrydet eval $r/best.pt datasets/field --split val --img $img --out $r/eval-field-val-$img
    berrydet eval $r/best.pt datasets/field --split val --img $img --tta --out $r/eval-field-val-$img-tta
done
# RULE.txt's choice: 512 px with --tta (validation AP50 0.708); kept. The test photos, once each:
berrydet eval $r/best.pt datasets/field --split test --img 512 --tta --out $r/eval-field-test-512-tta --unmatched 24
berrydet eval $r/best.pt datasets/field --split test --img 416 --out $r/eval-field-test-416
# RULE-CURVE.txt: 30 real photos from its weights (the script also scores the test photos at 416 px)
python -m research.field_learning_curve datasets/field $r/best.pt runs/curve-field-s8 --sizes 30 --starts synthetic
c=runs/curve-field-s8
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split val --img 512 --out $c/synthetic-30/eval-val-512
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split val --img 608 --out $c/synthetic-30/eval-val-608
# the small files
keep $r det-field-s8 eval-field-val-416=field-val-416 eval-field-val-416-tta=field-val-416-tta \
    eval-field-val-512=field-val-512 eval-field-val-512-tta=field-val-512-tta eval-field-val-608=field-val-608 \
    eval-field-val-608-tta=field-val-608-tta eval-field-test-416=field-test-416 eval-field-test-512-tta=field-test-512-tta
keep $c/synthetic-30 curve-field-s8/synthetic-30 eval-val=val eval-val-512=val-512 eval-val-608=val-608 eval-test=test
cp $c/curve.json $D/curve-field-s8/
