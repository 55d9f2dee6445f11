#!/bin/bash
# Every command of the record 2026-12-22-field-plants, in the order run (2 cores, gl).
set -e
git --git-dir=strawberryPicker.git archive HEAD legacy/datasets/dataset_3class_backup | tar x -C photos
berrydata import photos/legacy/datasets/dataset_3class_backup --format yolo --map 0=ripe --partial-labels \
    --missing-labels empty --out datasets/field
berrydata collect --recipe field --out datasets/field-v3
berrydata collect --recipe docs/experiments/2026-12-22-field-plants/field_v4.toml --out datasets/field-v4
berrydet train datasets/field-v4 --config berry-s16 --out runs/det-v4
berrydet train datasets/field-v3 --config berry-s16 --out runs/det-v3
# the validation photos (every choice), each detector
for v in v4 v3; do
  r=runs/det-$v
  berrydet eval $r/best.pt datasets/field --split val --out $r/eval-field-val --unmatched 24
  berrydet eval $r/best.pt datasets/field --split val --img 512 --out $r/eval-field-val-512
  berrydet eval $r/best.pt datasets/field --split val --img 608 --out $r/eval-field-val-608
  python docs/experiments/2026-12-22-field-plants/boxes.py $r/best.pt datasets/field --split val --out $r/boxes-val.json
  berrydet eval $r/best.pt datasets/field-$v --split test --out $r/eval-rendered-test
done
