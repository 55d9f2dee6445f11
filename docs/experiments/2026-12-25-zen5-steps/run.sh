#!/bin/bash
# What this record ran (2 cores, gl), from the repository root. DET: a yolov2-tiny x0.5 checkpoint (its weights do
# not matter to the timings: the record used the one-epoch detector of record simd-levels, step 3).
set -e
D=docs/experiments/2026-12-25-zen5-steps
LP_NUM_THREADS=1 python docs/experiments/2026-12-20-same-data-faster/step_costs.py $DET | tee $D/step_costs.txt
LP_NUM_THREADS=2 python bench/actors.py --detector $DET --oracle-size 320 --actors 1,2 --modes parallel --steps 600 \
    --repeats 3 | tee $D/actors.txt
# The oracle in fp32 and bf16, batches of 1 and 8 (three runs in turn, alone on the machine)
for i in 1 2 3; do python $D/oracle_costs.py $DET; done | tee $D/oracle_costs.txt
