#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, AVX2, no AVX-512, no GPU; Mesa
# llvmpipe). OLD is a checkout of commit ce57030 (before this record), NEW one of commit e26821b; each
# runs its own berrydata (python -m from its folder, or PYTHONPATH). Run from the top of NEW.
R=docs/experiments/2026-12-20-same-data-faster
D=$PWD/$R
export LP_NUM_THREADS=2
# before the changes: where a detector-rewarded step's time goes, and training's steps/s (alone on the
# machine); the detector is a timing stand-in of the cpu scale's oracle architecture (stride 32, x0.5),
# trained briefly on a small paper collection
python -m berrydata collect --recipe paper --out /tmp/w/ds --plants 40 --views 10 --workers 2
python -m berrydet train /tmp/w/ds --out /tmp/w/det --config yolov2 --width 0.5 --epochs 2 --quiet
DET=/tmp/w/det/best.pt
python bench/actors.py --detector $DET --oracle-size 320 --actors 1 --steps 600 --repeats 1 > $R/actors_old.txt
# the same datasets: 4 plants x 20 views of each recipe, every file hashed, OLD and NEW (NEW's ran beside
# another experiment at nice 19: its time is not measured)
for c in OLD NEW; do for r in paper field tabletop; do
  (cd ${!c} && python -m berrydata collect --recipe $r --plants 4 --renderer gl --workers 2 --overwrite --out /tmp/hash-$c-$r > /dev/null)
  (cd /tmp/hash-$c-$r && find . -type f | sort | xargs sha1sum) > /tmp/hash-$c-$r.txt
done; done
for r in paper field tabletop; do cmp /tmp/hash-OLD-$r.txt /tmp/hash-NEW-$r.txt && echo "$r: every file the same"; done > $R/hashes.txt
# alone on the machine: where a view's time goes in one process, OLD then NEW, then NEW then OLD
for c in OLD NEW; do
  echo "$c: $(cd /tmp && PYTHONPATH=${!c} python $D/stages.py field paper | tr '\n' ' ')"
done > $R/stages.txt
for c in NEW OLD; do
  echo "$c round 2: $(cd /tmp && PYTHONPATH=${!c} python $D/stages.py field paper | tr '\n' ' ')"
done >> $R/stages.txt
# one validation of a fresh agent on the 30 validation plants: one environment after another, or 8 together
python bench/validation.py --envs 1,8 --repeats 1 > $R/validation_truth.txt
# NEW: a training step's parts
python $R/step_costs.py $DET > $R/step_costs.txt
# OLD, alone, before the changes (the same code as learner_threads.py, then a one-off script): training's
# steps/s with the learner at 1 or 2 torch threads
for t in 1 2; do python $R/learner_threads.py $DET $t 700 | tail -1; done > $R/learner_threads.txt
