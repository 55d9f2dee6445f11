#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, Zen 3: AVX2, no AVX-512, no GPU;
# Mesa llvmpipe). Checkouts, each running its own berrydata (python -m from its folder, or PYTHONPATH):
# OLD commit 17ac47c (before the changes); MID commit 0bcc1ec (the berry mask by lookup, and the photo's
# sensor noise through the normal's quantile table, tried and not kept); NEW commit aa1bb57
# (the berry mask, the berry meshes built together; the sensor noise as in OLD); BB commit bb480f6 (MID with
# the berry meshes built together). Run from the top of NEW.
R=docs/experiments/2026-12-24-field-collection-exact
D=$PWD/$R
# the datasets: 2 plants x 20 views of each recipe, every file hashed (one worker, LP_NUM_THREADS=1, beside
# another job at nice 19: not timed): OLD against MID, MID against commit bb480f6 (MID with the berry
# meshes built together), OLD against NEW
bash $R/hashes.sh $OLD $MID 2 > $R/hashes_old_mid.txt
bash $R/hashes.sh $MID $BB 2 > $R/hashes_mid_bb480f6.txt
bash $R/hashes.sh $OLD $NEW 2 > $R/hashes_old_new.txt
# alone on the machine, LP_NUM_THREADS=2:
# a field row's berry meshes alone, OLD then NEW, twice
for c in OLD NEW OLD NEW; do echo "$c: $(cd /tmp && PYTHONPATH=${!c} python $D/berries_ab.py)"; done > $R/berries_ab.txt
# the camera's effects alone on the recipe field's draws, OLD then MID, twice: what the noise table saves
for c in OLD MID OLD MID; do echo "$c: $(cd /tmp && PYTHONPATH=${!c} python $D/photo_ab.py)"; done > $R/photo_ab.txt
# each further plant's cost, OLD and NEW in turn (the order alternates by round)
python $R/sizes_ab.py --rounds 3 paper field --checkouts OLD=$OLD NEW=$NEW > $R/sizes_ab.txt
