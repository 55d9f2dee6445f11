#!/bin/bash
# Every command of the record 2026-12-22-field-plants, in the order run (2 cores, gl), from a checkout
# with the photos' repository (theonegareth/strawberryPicker) beside it.
set -e
D=docs/experiments/2026-12-22-field-plants
keep() { python docs/experiments/2026-12-18-field-rows/keep.py "$@" --into $D; }
# A detector's evaluations on the validation photos at the three input sizes, and its box diagnostic
val_evals() {
    berrydet eval $1/best.pt datasets/field --split val --out $1/eval-field-val --unmatched 24
    berrydet eval $1/best.pt datasets/field --split val --img 512 --out $1/eval-field-val-512
    berrydet eval $1/best.pt datasets/field --split val --img 608 --out $1/eval-field-val-608
    python $D/boxes.py $1/best.pt datasets/field --split val --out $1/boxes-val.json
}
# Its small files: RUN NAME, then the evaluations beyond the validation ones as EVAL=LABEL
keep_run() {
    keep $1 $2 eval-field-val=field-val eval-field-val-512=field-val-512 eval-field-val-608=field-val-608 "${@:3}"
}
git --git-dir=strawberryPicker/.git archive HEAD legacy/datasets/dataset_3class_backup | tar x -C photos
berrydata import photos/legacy/datasets/dataset_3class_backup --format yolo --map 0=ripe --partial-labels \
    --missing-labels empty --out datasets/field
berrydata collect --recipe field --out datasets/field-v3                  # field v3 (the recipe field before this record)
berrydata collect --recipe $D/field_v4.toml --out datasets/field-v4
berrydet train datasets/field-v4 --config berry-s16 --out runs/det-v4
berrydet train datasets/field-v3 --config berry-s16 --out runs/det-v3     # stopped unscored in its first epoch (RULE-V5.txt)
r=runs/det-v4
val_evals $r
berrydata collect --recipe $D/field_v5.toml --out datasets/field-v5       # after RULE-V5.txt
berrydet eval $r/best.pt datasets/field --split test --out $r/eval-field-test --unmatched 24   # beside the collection
berrydet eval $r/best.pt datasets/field-v4 --split test --out $r/eval-rendered-test
berrydet train datasets/field-v5 --config berry-s16 --out runs/det-v5
keep_run $r det-v4 eval-field-test=field-test eval-rendered-test=rendered-test
cp $r/boxes-val.json $D/det-v4/
r=runs/det-v5
val_evals $r
berrydet eval $r/best.pt datasets/field --split test --out $r/eval-field-test --unmatched 24
berrydet eval $r/best.pt datasets/field --split test --img 608 --out $r/eval-field-test-608 --unmatched 24
berrydet eval $r/best.pt datasets/field-v5 --split test --out $r/eval-rendered-test
keep_run $r det-v5 eval-field-test=field-test eval-field-test-608=field-test-608 eval-rendered-test=rendered-test
cp $r/boxes-val.json $D/det-v5/
berrydata show datasets/field-v4 --split train --n 8 --cols 4 --out /tmp/v4.png   # field-v4-train.jpg
berrydata show datasets/field-v5 --split train --n 8 --cols 4 --out /tmp/v5.png   # field-v5-train.jpg
python -m research.recipe_sheet --recipes paper,field,tabletop --photos datasets/field-sample --out docs/recipes.jpg
python $D/boxes.py runs/det-v5/best.pt datasets/field --split val --img 608 --out runs/det-v5/boxes-val-608.json
berrydata collect --recipe $D/field_v6.toml --out datasets/field-v6       # after RULE-V6.txt
berrydet train datasets/field-v6 --config berry-s16 --out runs/det-v6
r=runs/det-v6
val_evals $r
berrydet eval $r/best.pt datasets/field --split test --out $r/eval-field-test --unmatched 24   # v6 not kept (RULE-V6.txt)
berrydet eval $r/best.pt datasets/field-v6 --split test --out $r/eval-rendered-test
keep_run $r det-v6 eval-field-test=field-test eval-rendered-test=rendered-test
cp $r/boxes-val.json $D/det-v6/
python $D/boxes.py $r/best.pt datasets/field --split val --img 608 --out $D/det-v6/boxes-val-608.json
cp runs/det-v5/boxes-val-608.json $D/det-v5/
berrydata show datasets/field-v6 --split train --n 8 --cols 4 --out /tmp/v6.png   # field-v6-train.jpg
python -m research.field_learning_curve datasets/field runs/det-v5/best.pt runs/curve5 --starts synthetic
python -m research.field_learning_curve datasets/field runs/det-v5/best.pt runs/curve5 --sizes 302 --starts scratch
python -m research.field_learning_curve datasets/field runs/det-v5/best.pt runs/curve5 --sizes 10,30,100 --starts scratch
python -m research.field_learning_curve datasets/field runs/det-v5/best.pt runs/curve5 --starts none   # curve.json, curve.png
# curve5/: curve.json, curve.png and each run's keep.py files (synthetic-0: its two evaluations' metrics)
berrydata collect --recipe $D/field_v7.toml --out datasets/field-v7       # after RULE-V7.txt
berrydet train datasets/field-v7 --config berry-s16 --out runs/det-v7
r=runs/det-v7
val_evals $r
python $D/boxes.py $r/best.pt datasets/field --split val --img 608 --out $r/boxes-val-608.json
berrydata collect --recipe field --out datasets/field-v5                  # after RULE-JITTER.txt (the recipe field is v5)
berrydet eval $r/best.pt datasets/field --split test --out $r/eval-field-test --unmatched 24   # v7 not kept (RULE-V7.txt)
berrydet eval $r/best.pt datasets/field-v7 --split test --out $r/eval-rendered-test
keep_run $r det-v7 eval-field-test=field-test eval-rendered-test=rendered-test
cp $r/boxes-val.json $r/boxes-val-608.json $D/det-v7/
berrydet train datasets/field-v5 --config berry-s16 --scale-jitter 0.5 --out runs/det-v5-j50
r=runs/det-v5-j50
val_evals $r
python $D/boxes.py $r/best.pt datasets/field --split val --img 608 --out $r/boxes-val-608.json
berrydet eval $r/best.pt datasets/field --split test --out $r/eval-field-test --unmatched 24   # not kept (RULE-JITTER.txt)
berrydet eval $r/best.pt datasets/field-v5 --split test --out $r/eval-rendered-test
keep_run $r det-v5-j50 eval-field-test=field-test eval-rendered-test=rendered-test
cp $r/boxes-val.json $r/boxes-val-608.json $D/det-v5-j50/
berrydet train datasets/field-v5 --config berry --epochs 6 --out runs/det-v5-s8   # after RULE-S8.txt and RULE-TTA.txt
r=runs/det-v5-s8
val_evals $r
python $D/boxes.py $r/best.pt datasets/field --split val --img 608 --out $r/boxes-val-608.json
berrydet eval $r/best.pt datasets/field --split val --tta --out $r/eval-field-val-tta
berrydet eval $r/best.pt datasets/field --split val --img 512 --tta --out $r/eval-field-val-512-tta
berrydet eval $r/best.pt datasets/field --split val --img 608 --tta --out $r/eval-field-val-608-tta
berrydet eval $r/best.pt datasets/field --split test --out $r/eval-field-test --unmatched 24   # not kept (RULE-S8.txt)
berrydet train datasets/field-v5 --config berry-s16 --out runs/det-v5    # v5's detector again (RULE-TTA.txt)
berrydet eval $r/best.pt datasets/field-v5 --split test --out $r/eval-rendered-test   # beside the training
keep_run $r det-v5-s8 eval-field-val-tta=field-val-tta eval-field-val-512-tta=field-val-512-tta \
    eval-field-val-608-tta=field-val-608-tta eval-field-test=field-test eval-rendered-test=rendered-test
cp $r/boxes-val.json $r/boxes-val-608.json $D/det-v5-s8/
r=runs/det-v5       # v5's detector again: the record's validation figures, then --tta (RULE-TTA.txt)
berrydet eval $r/best.pt datasets/field --split val --out $r/eval-field-val --unmatched 24
berrydet eval $r/best.pt datasets/field --split val --img 512 --out $r/eval-field-val-512
berrydet eval $r/best.pt datasets/field --split val --img 608 --out $r/eval-field-val-608
berrydet eval $r/best.pt datasets/field --split val --tta --out $r/eval-field-val-tta
berrydet eval $r/best.pt datasets/field --split val --img 512 --tta --out $r/eval-field-val-512-tta
berrydet eval $r/best.pt datasets/field --split val --img 608 --tta --out $r/eval-field-val-608-tta
keep $r det-v5 eval-field-val=field-val eval-field-val-512=field-val-512 eval-field-val-608=field-val-608 \
    eval-field-val-tta=field-val-tta eval-field-val-512-tta=field-val-512-tta eval-field-val-608-tta=field-val-608-tta
# (results.csv restored to the first training's; the retraining's as det-v5/results-retrained.csv)
# after RULE-CURVE608.txt: the two compared runs of the curve again, at their own input size
python -m research.field_learning_curve datasets/field runs/det-v5/best.pt runs/curve5 --sizes 30 --starts synthetic
python -m research.field_learning_curve datasets/field runs/det-v5/best.pt runs/curve5 --sizes 302 --starts scratch
c=runs/curve5      # beside the scratch-302 training, then after it
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split val --img 512 --out $c/synthetic-30/eval-val-512
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split val --img 608 --out $c/synthetic-30/eval-val-608
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split test --img 512 --out $c/synthetic-30/eval-test-512
berrydet eval $c/scratch-302/best.pt $c/field-302 --split val --img 512 --out $c/scratch-302/eval-val-512
berrydet eval $c/scratch-302/best.pt $c/field-302 --split val --img 608 --out $c/scratch-302/eval-val-608
# each evaluation's metrics-*.json into curve5/synthetic-30/ and curve5/scratch-302/ (keep.py, their results.csv as first kept)
# after RULE-S8-CURVE.txt: 30 real photos from the stride-8 detector's weights
python -m research.field_learning_curve datasets/field runs/det-v5-s8/best.pt runs/curve-s8 --sizes 30 --starts synthetic
c=runs/curve-s8
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split val --img 512 --out $c/synthetic-30/eval-val-512
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split val --img 608 --out $c/synthetic-30/eval-val-608
berrydet eval $c/synthetic-30/best.pt $c/field-30 --split test --img 512 --out $c/synthetic-30/eval-test-512
keep $c/synthetic-30 curve-s8/synthetic-30 eval-val=val eval-val-512=val-512 eval-val-608=val-608 eval-test=test eval-test-512=test-512
cp $c/curve.json $D/curve-s8/
