#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, AVX2, no AVX-512, no GPU; Mesa
# llvmpipe), alone on the machine. NEW is a checkout of commit 975c534 (the beds, runners and field of
# view), OLD one of commit 06c308e (before them); each runs its own berrydata (python -m from its folder).
# pairs.py (two commands timed in turn; the median of the pairs' ratios) is the field-collection-speed record's.
R=docs/experiments/2026-12-19-beds-runners-fov
export LP_NUM_THREADS=2
# whole collections, 8 plants x 20 views, 2 workers, gl
c() { echo "cd $1 && python -m berrydata collect --recipe $2 --plants 8 --renderer gl --workers 2 --overwrite --out /tmp/pairs-$(basename $2 .toml)-$(basename $1)"; }
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 3 "$(c $NEW field)" "$(c $OLD field)" > $R/pairs_field_new_old.txt
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 3 "$(c $NEW $PWD/$R/field_beds.toml)" "$(c $NEW field)" > $R/pairs_beds_field.txt
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 3 "$(c $NEW $PWD/$R/field_runners.toml)" "$(c $NEW field)" > $R/pairs_runners_field.txt
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 3 "$(c $NEW $PWD/$R/field_fov.toml)" "$(c $NEW field)" > $R/pairs_fov_field.txt
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 3 "$(c $NEW field)" "$(c $NEW paper)" > $R/pairs_field_paper.txt
# plants built of the 27 of field_beds (8 plants, 20 views each) and the images' share of other beds' pixels
python $R/built.py $R/field_beds.toml > $R/built_beds.txt
# after commit 059db3d (a world built faster, the same numbers), NEW2 a checkout of it:
c() { echo "cd $1 && python -m berrydata collect --recipe $2 --plants 8 --renderer gl --workers 2 --overwrite --out /tmp/pairs-$(basename $2 .toml)-$(basename $1)"; }
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 5 "$(c $NEW2 field)" "$(c $NEW2 paper)" > $R/pairs_field_paper_fast.txt
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 5 "$(c $NEW2 field)" "$(c $NEW field)" > $R/pairs_field_fast_new.txt
(cd $NEW2 && python $PWD/$R/sizes.py --rounds 3 paper field tabletop) > $R/sizes.txt
(cd $NEW2 && PYTHONPATH=$NEW2 python $PWD/$R/per_view.py field paper tabletop paper) > $R/per_view.txt
# the start-up: NEW3 a checkout of commit d173329 (the probe's child imports the context alone), OLD3 of e43439f (before it)
d() { echo "cd $1 && python -m berrydata collect --out /tmp/start-$(basename $1) --overwrite $2"; }
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 5 "$(d $NEW3 '--plants 1 --views 1')" "$(d $OLD3 '--plants 1 --views 1')" > $R/pairs_start_1x1.txt
python docs/experiments/2026-12-19-field-collection-speed/pairs.py --runs 5 "$(d $NEW3 '')" "$(d $OLD3 '')" > $R/pairs_start_demo.txt
