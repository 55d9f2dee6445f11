#!/bin/bash
# What this record ran, on a CPU with AVX-512 (numpy X86_V3+X86_V4+AVX512_ICL, torch AVX512, AVX512-BF16).
# RUN0: reproduce-cpu-five-seeds' run folder (its stage markers); W: a scratch folder.
set -e
RUN0=${RUN0:-docs/experiments/2026-12-24-reproduce-cpu-five-seeds/run}; W=${W:-simd-levels}
W=$(realpath -m "$W")   # steps below change folder
HERE=$(cd "$(dirname "$0")" && pwd)
HOLD_NPY="X86_V4 AVX512_ICL"   # numpy 2.4's dispatch targets above AVX2
export LP_NUM_THREADS=2
# 1. the paper recipe's 7000 images, native and with numpy held at AVX2; hashed against the run's marker
mkdir -p $W/native $W/held
(cd $W/native && berrydata collect --recipe paper --out dataset --quiet)
(cd $W/held && NPY_DISABLE_CPU_FEATURES="$HOLD_NPY" berrydata collect --recipe paper --out dataset --quiet)
sha256sum $W/native/dataset/dataset.json $W/native/dataset/annotations/*.json $W/held/dataset/dataset.json \
  $W/held/dataset/annotations/*.json; cat $RUN0/stages/dataset.json      # -> dataset_hashes.txt
# 2. 2 plants x 20 views of each recipe, one worker, native and held, every file hashed -> small_hashes.txt
for v in native held; do for r in paper field tabletop; do
  E=""; [ $v = held ] && E="$HOLD_NPY"
  LP_NUM_THREADS=1 NPY_DISABLE_CPU_FEATURES="$E" berrydata collect --recipe $r --plants 2 --renderer gl --workers 1 \
    --overwrite --quiet --out $W/small-$v-$r
  (cd $W/small-$v-$r && find . -type f | sort | xargs sha1sum) > $W/small-$v-$r.txt
done; done
# 3. the detector stage's training, first steps (probes.txt) and first epoch (detector-held-fp32-epoch1.csv),
#    in the held dataset's folder, with numpy, torch and oneDNN held at AVX2 and fp32
(cd $W/held && python $HERE/steps_probe.py 4 && env "NPY_DISABLE_CPU_FEATURES=$HOLD_NPY" ATEN_CPU_CAPABILITY=avx2 \
  ONEDNN_MAX_CPU_ISA=AVX2 python $HERE/steps_probe.py 4)
(cd $W/held && env "NPY_DISABLE_CPU_FEATURES=$HOLD_NPY" ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2 \
  berrydet train dataset --out detector --config yolov2 --width 0.5 --epochs 6 --quiet --precision fp32)  # stopped after epoch 1
# 4. the runner end to end: a smoke run made at the lowest level (numpy baseline, torch DEFAULT), moved with its
#    small files and a command still to run that needs the detector, resumed natively; and the same with the
#    markers' simd removed (what the runner did before) -> runner_e2e.txt
mkdir -p $W/e2e && cd $W/e2e
env NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4 AVX512_ICL" ATEN_CPU_CAPABILITY=default ONEDNN_MAX_CPU_ISA=SSE41 \
  berryrl reproduce --out low --scale smoke
for d in moved control; do mkdir $d
  tar -C low --exclude='*.pt' --exclude=./dataset/images --exclude=./dataset/annotations -cf - . | tar -C $d -xf -
  rm $d/stages/evaluations.json $d/stages/report.json; rm -rf $d/eval/baselines-detector; done
python -c "import json, pathlib
for f in pathlib.Path('control/stages').glob('*.json'):
    m = json.loads(f.read_text()); m.pop('simd', None); f.write_text(json.dumps(m, indent=2))"
berryrl reproduce --out moved --scale smoke          # exit 0: made again held, the run's bytes
berryrl reproduce --out control --scale smoke || true  # exit 2: other bytes
# 5. OpenCV's dispatch (the camera effects of the recipes field and tabletop): 2 plants x 20 views with numpy held
#    at AVX2, OpenCV native (AVX-512) against OpenCV held too (OPENCV_CPU_DISABLE) -> opencv_hashes.txt
export LP_NUM_THREADS=1
for r in field tabletop; do for o in "" "AVX_VNNI,AVX512-SKX,AVX512-CLX"; do
  env "NPY_DISABLE_CPU_FEATURES=$HOLD_NPY" ${o:+OPENCV_CPU_DISABLE=$o} berrydata collect --recipe $r --plants 2 \
    --renderer gl --workers 1 --overwrite --out $W/cv-$r-${o:+held} > /dev/null
  (cd $W/cv-$r-${o:+held} && find . -type f | sort | xargs sha1sum) > $W/cv-$r-${o:+held}.txt
done; echo "$r: $(diff $W/cv-$r-.txt $W/cv-$r-held.txt | grep -c '^>') of $(wc -l < $W/cv-$r-held.txt) files differ"
done | tee $HERE/opencv_hashes.txt
