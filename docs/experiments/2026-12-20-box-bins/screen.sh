#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, AVX2, no GPU), from checkouts of
# the commits named (berrydet's code as it trained them): 8a47313 (the base, before --box-bins existed)
# and 2a037db (--box-bins). After bins16-s0 the next runs followed RULE.txt (its seed 0 passed the
# seed-0 test: 0.597 against 0.578). D is the paper recipe's dataset (berrydata collect --recipe paper).
# Run from the repository's root.
D=${D:-datasets/paper}
O=${O:-runs/abl34c}
R=docs/experiments/2026-12-20-box-bins
run() { name=$1; shift; berrydet train $D --epochs 2 --out $O/$name "$@" > $O/$name.log 2>&1; }
ev() { OMP_NUM_THREADS=1 berrydet eval $O/$1/best.pt $D --split val --out $O/$1/eval-val; }  # beside the next run
run base-s0                             # commit 8a47313
ev base-s0
run bins16-s0 --box-bins 16             # commit 2a037db
ev bins16-s0
run bins16-s1 --box-bins 16 --seed 1    # commit 2a037db
ev bins16-s1
run base-s1 --seed 1                    # commit 8a47313
ev base-s1
# the second candidate of RULE.txt, from a checkout of d4b2893 (its seed 0 passed the seed-0 test:
# 0.584 against 0.578, so seed 1 ran)
run cscale1-s0 --close-scale 1          # commit d4b2893
ev cscale1-s0
run cscale1-s1 --close-scale 1 --seed 1 # commit d4b2893
ev cscale1-s1
# the record's copies: each run's results.csv and args.json, and its eval-val/metrics.json less the PR curve
keep() {  # keep NAME...: the record's copies of each run
  for n; do
    cp $O/$n/results.csv $R/$n.results.csv; cp $O/$n/args.json $R/$n.args.json
    python -c "import json,sys; m=json.load(open(sys.argv[1])); m.pop('pr_curve'); print(json.dumps(m, indent=1))" \
      $O/$n/eval-val/metrics.json > $R/$n.val.json
  done
}
keep base-s0 base-s1 bins16-s0 bins16-s1 cscale1-s0 cscale1-s1
# the full run (FULL-RULE.txt, written before it started), from a checkout of 265c031, on a later machine of
# the same kind (an earlier start of the same command on the screens' machine stopped after 6 epochs
# when that machine was ended, its files with it); by the rule the run was not kept, so the test split
# and the canopies were not scored
berrydet train $D --box-bins 16 --epochs 10 --out $O/final-10ep > $O/final-10ep.log 2>&1
berrydet eval $O/final-10ep/best.pt $D --split val --out $O/final-10ep/eval-val
keep final-10ep
# what a step costs, on the quiet machine after the screens (commit of the record): the loss's forward
# and backward, the old decode against the new (git worktree add /tmp/old 2a037db), and a training step
# and the oracle of each model side by side (the record's commit)
python $R/loss_time.py /tmp/old . > $R/loss_time.txt
python bench/detector.py --models yolov2-tiny-s8:0.5:decoupled,yolov2-tiny-s8:0.5:decoupled:16 --loss berry --repeats 20 > $R/bench_detector.txt
# the default model's oracle before the oracle's maximum came from the confidences alone (a checkout of 8a47313)
(cd /tmp/before && PYTHONPATH=/tmp/before python bench/detector.py --models yolov2-tiny-s8:0.5:decoupled --repeats 20 --no-onnx) > $R/bench_detector_before.txt
# after the full run, on its machine (commit a5771be: the one-copy join), three runs in a row
for i in "" _2 _3; do
  python bench/detector.py --models yolov2-tiny-s8:0.5:decoupled,yolov2-tiny-s8:0.5:decoupled:16 --loss berry --repeats 20 > $R/bench_detector_join$i.txt
done
# eight bins, one seed (RULE-BINS8.txt, written before it), from a checkout of e9629a4, on the full run's machine
berrydet train $D --epochs 2 --box-bins 8 --out $O/bins8-s0 > $O/bins8-s0.log 2>&1
berrydet eval $O/bins8-s0/best.pt $D --split val --out $O/bins8-s0/eval-val
keep bins8-s0
