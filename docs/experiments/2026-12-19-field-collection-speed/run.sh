#!/bin/bash
# Every command of the record, in the order run, on 2 cores (AMD EPYC, AVX2, no AVX-512, no GPU; Mesa
# 22.3.6 llvmpipe), alone on the machine. OLD is a checkout of commit 346112a (before the changes), NEW
# one of commit 2226bce (which added this record; the environment's lines: the commit after it); each
# runs its own bench/ and berrydata.
R=docs/experiments/2026-12-19-field-collection-speed
export LP_NUM_THREADS=2
(cd $OLD && python bench/collect.py --renderers gl --recipes paper,field --plants 12 --repeats 3) > $R/bench_collect_old.txt
(cd $NEW && python bench/collect.py --renderers gl --recipes paper,field --plants 12 --repeats 3) > $R/bench_collect_new.txt
# whole collections, 8 plants x 20 views, 2 workers: the field recipe against the paper's, and new against old
c() { echo "cd $1 && python -m berrydata collect --recipe $2 --plants 8 --renderer gl --workers 2 --overwrite --out /tmp/pairs-$2-$(basename $1)"; }
python $R/pairs.py --runs 5 "$(c $NEW field)" "$(c $NEW paper)" > $R/pairs_field_paper_new.txt
python $R/pairs.py --runs 5 "$(c $OLD field)" "$(c $OLD paper)" > $R/pairs_field_paper_old.txt
python $R/pairs.py --runs 5 "$(c $NEW field)" "$(c $OLD field)" > $R/pairs_field_new_old.txt
# the oracle with its BatchNorms folded and unfolded, alternating call by call
(cd $NEW && python bench/detector.py --models yolov2-tiny-s8:0.5:decoupled,yolov2-tiny:0.5 --repeats 20) > $R/bench_detector.txt
python $R/pairs.py --runs 5 "$(c $NEW paper)" "$(c $OLD paper)" > $R/pairs_paper_new_old.txt
# the environment (the paper's plant, one episode's sun and look-at point): no slower with the tiles
(cd $OLD && python bench/env.py --no-ddpg --renderers gl --steps 200) | tail -9 > $R/bench_env_old.txt
(cd $NEW && python bench/env.py --no-ddpg --renderers gl --steps 200) | tail -9 > $R/bench_env_new.txt
