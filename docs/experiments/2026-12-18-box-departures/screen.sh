#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMX, no GPU), from checkouts of the commits
# named (berrydet's code as it trained them). The base is the box-quality record's two 2-epoch runs of the
# stride-8 model (runs/abl34/s8, s8-s1: today's berry-s8 config at 2 epochs), whose code path is unchanged.
D=datasets/paper
O=runs/abl34b
run() { name=$1; shift; berrydet train $D --epochs 2 --out $O/$name "$@" > $O/$name.log 2>&1; }
# commit 187db09 (the checkout /tmp/q1): the objectness loss and the mosaic schedule
run qfl --obj-loss qfl
run mosaic-close1 --mosaic 0.5 --close-mosaic 1
# meanwhile (during the mosaic screen), from the working tree: the coupled head's 12-epoch model on
# validation under bf16 autocast, and its reward decisions in fp32 and bf16
berrydet eval runs/abl34/s8-12ep/best.pt $D --split val --precision bf16 --out $O/s8-12ep-eval-val-bf16
python docs/experiments/2026-12-18-box-departures/agree.py runs/abl34/s8-12ep/best.pt $D
# commit 0d4afe6 (the checkout /tmp/q2): the head and the assignment; then seed 1 of the one that passed
# the rule in RULE.txt (written when only the first screen had finished)
run decoupled --head decoupled
run task --assign task
run decoupled-s1 --head decoupled --seed 1
for n in qfl mosaic-close1 decoupled task; do   # each after its run; decoupled-s1's after the final run
  berrydet eval $O/$n/best.pt $D --split val --out $O/$n/eval-val
done
# the final run: the kept change at the default's 12 epochs, alone on the cores; scored on validation,
# once on the test split (fp32, and bf16 for the oracle's figure) and on the held-out canopies
R=$O/dec-12ep
berrydet train $D --head decoupled --out $R
berrydet eval $R/best.pt $D --split val --out $R/eval-val
berrydet eval $R/best.pt $D --split test --out $R/eval-test
berrydet eval $R/best.pt datasets/sparse --split test --out $R/eval-sparse
berrydet eval $R/best.pt datasets/dense --split test --out $R/eval-dense
# from here on, from the working tree at commit bccc48e (the checkout above had no --precision)
for i in "" _2 _3; do   # three runs in a row, all reported
  python bench/detector.py --models yolov2-tiny-s8:0.5,yolov2-tiny-s8:0.5:decoupled --repeats 20 > bench_detector$i.txt
done
berrydet eval $R/best.pt $D --split test --precision bf16 --out $R/eval-test-bf16
berrydet eval $O/decoupled-s1/best.pt $D --split val --out $O/decoupled-s1/eval-val
# the oracle's rewards in fp32 and under bf16 autocast, on the validation images
python docs/experiments/2026-12-18-box-departures/agree.py runs/abl34/s8-12ep/best.pt $D
python docs/experiments/2026-12-18-box-departures/agree.py $R/best.pt $D
# a second training seed of the final run (the same command with --seed 1) was started and stopped after 2 of 12 epochs, for time
