#!/usr/bin/env bash
# The learner's convolutions in NHWC (channels_last) against NCHW, side by side on one machine, alone on it.
# BEFORE: a checkout of the commit before the change (git worktree add --detach $BEFORE 518558a);
# DET: the cpu scale's oracle (berryrl reproduce --scale cpu: detector/best.pt, yolov2-tiny x0.5).
set -euo pipefail
R=docs/experiments/2026-12-24-nhwc-learner
for i in 1 2 3; do for c in $BEFORE .; do echo "== $c"
    PYTHONPATH=$c LP_NUM_THREADS=2 python docs/experiments/2026-12-20-same-data-faster/step_costs.py $DET
done; done > $R/step_costs_ab.txt
LP_NUM_THREADS=2 python bench/actors.py --detector $DET --oracle-size 320 --actors 1 --modes parallel,serial \
    --steps 500 --repeats 3 --before $BEFORE > $R/actors_ab.txt
