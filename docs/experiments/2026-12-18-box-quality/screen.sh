#!/bin/bash
# The 2-epoch screening runs, one departure at a time against the default config (berry), from a
# checkout of commit e9b48be (berrydet's code as it trained them), in turn on 2 cores (lighter work beside them at times); then `berry` was
# the stride-16 model: from a later checkout, add --config berry-s16 to each 2-epoch run.
D=datasets/paper
R=runs/abl34
run() {
  name=$1; shift
  if [ -f $R/$name/eval-val/metrics.json ]; then return; fi
  python -m berrydet train $D --epochs 2 --out $R/$name "$@" > $R/$name.log 2>&1 || { echo "FAILED $name"; return; }
  python -m berrydet eval $R/$name/best.pt $D --split val --out $R/$name/eval-val >> $R/$name.log 2>&1
}
run base-bf16-s0
run base-fp32-s0 --precision fp32
run base-bf16-s1 --seed 1
run cells3 --cells 3
run s8 --model yolov2-tiny-s8
run objbce --obj-loss bce
run s8-s1 --model yolov2-tiny-s8 --seed 1
# the final run: the winner at the epochs that fit 45 min of training, scored once on test
python -m berrydet train $D --model yolov2-tiny-s8 --epochs 12 --out $R/s8-12ep
python -m berrydet eval $R/s8-12ep/best.pt $D --split val --out $R/s8-12ep/eval-val
python -m berrydet eval $R/s8-12ep/best.pt $D --split test --out $R/s8-12ep/eval-test
python -m berrydet eval $R/s8-12ep/best.pt datasets/sparse --split test --out $R/s8-12ep/eval-sparse
python -m berrydet eval $R/s8-12ep/best.pt datasets/dense --split test --out $R/s8-12ep/eval-dense
