#!/bin/bash
# Every command of the record 2026-12-25-field-default-seed2, in the order run (2 cores, gl), from the
# repository root, with the photos' repository (theonegareth/strawberryPicker) checked out at PHOTOS.
set -e
D=docs/experiments/2026-12-25-field-default-seed2
keep() { python docs/experiments/2026-12-18-field-rows/keep.py "$@" --into $D; }
berrydata import $PHOTOS/legacy/datasets/dataset_3class_backup --format yolo --map 0=ripe --partial-labels \
    --missing-labels empty --out datasets/field
# the collection as on an AVX2 CPU (docs/dataset.md, determinism across CPU types)
NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL" berrydata collect --recipe field --out datasets/field-recipe
echo "f49aab06d60a4eddcf80a621630da56cb444da10375a5b45136e2c206c4a7dd3  datasets/field-recipe/dataset.json" \
    | sha256sum -c -                                                    # the file seeds 0 and 1 trained on
berrydet train datasets/field-recipe --out runs/det-field-s8-seed2 --seed 2 --precision fp32   # after RULE.txt
r=runs/det-field-s8-seed2
for img in 416 512 608; do                                             # for information (RULE.txt)
    berrydet eval $r/best.pt datasets/field --split val --img $img --out $r/eval-field-val-$img
    berrydet eval $r/best.pt datasets/field --split val --img $img --tta --out $r/eval-field-val-$img-tta
done
# The test photos, once each (RULE.txt): the configuration's setting, and the figure every field detector has
berrydet eval $r/best.pt datasets/field --split test --img 512 --tta --out $r/eval-field-test-512-tta --unmatched 24
berrydet eval $r/best.pt datasets/field --split test --img 416 --out $r/eval-field-test-416
keep $r det-field-s8-seed2 eval-field-val-416=field-val-416 eval-field-val-416-tta=field-val-416-tta \
    eval-field-val-512=field-val-512 eval-field-val-512-tta=field-val-512-tta eval-field-val-608=field-val-608 \
    eval-field-val-608-tta=field-val-608-tta eval-field-test-416=field-test-416 eval-field-test-512-tta=field-test-512-tta
# RULE-CURVE.txt: 30 real photos from its weights (oneDNN held below bf16: --precision auto is fp32, as for seed 0)
ONEDNN_MAX_CPU_ISA=AVX512_CORE_VNNI python -m research.field_learning_curve datasets/field $r/best.pt \
    runs/curve-field-s8-seed2 --sizes 30 --starts synthetic
c=runs/curve-field-s8-seed2
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split val --img 512 --out $c/synthetic-30/eval-val-512
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split val --img 608 --out $c/synthetic-30/eval-val-608
mkdir -p $D/curve-field-s8-seed2
keep $c/synthetic-30 curve-field-s8-seed2/synthetic-30 eval-val=val eval-val-512=val-512 eval-val-608=val-608 eval-test=test
cp $c/curve.json $D/curve-field-s8-seed2/
