#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, Zen 3: AVX2, no AVX-512, no GPU;
# Mesa llvmpipe). OLD is a checkout of commit 17ac47c (before the changes), MID one of commit 0bcc1ec (the
# noise table and the berry mask), NEW one of the commit that adds this record (the berry meshes too);
# each runs its own berrydata (python -m from its folder, or PYTHONPATH). Run from the top of NEW.
R=docs/experiments/2026-12-24-sensor-noise-table
D=$PWD/$R
# the datasets: 2 plants x 20 views of each recipe, every file hashed (one worker, LP_NUM_THREADS=1, beside
# another job at nice 19: not timed), OLD against MID, then MID against NEW
bash $R/hashes.sh $OLD $MID 2 > $R/hashes_old_mid.txt
bash $R/hashes.sh $MID $NEW 2 > $R/hashes_mid_new.txt
# alone on the machine, LP_NUM_THREADS=2: each further plant's cost, OLD and NEW in turn (the order alternates by round)
python $R/sizes_ab.py --rounds 3 --checkouts OLD=$OLD NEW=$NEW paper field > $R/sizes_ab.txt
# the camera's effects alone on the recipe field's draws, OLD then NEW, twice
for c in OLD NEW OLD NEW; do echo "$c: $(cd /tmp && PYTHONPATH=${!c} python $D/photo_ab.py)"; done > $R/photo_ab.txt
# where a view's time goes in one process, OLD then NEW, then NEW then OLD
# (the same-data-faster record's script, timing two more functions: the berry meshes built together, the berry mask)
S=$PWD/docs/experiments/2026-12-20-same-data-faster/stages.py
export STAGES_MORE=berrydata.mesh:berry_world_meshes,berrydata.scene:Render.__post_init__
for c in OLD NEW NEW OLD; do echo "$c: $(cd /tmp && PYTHONPATH=${!c} python $S field paper | tr '\n' ' ')"; done > $R/stages.txt
