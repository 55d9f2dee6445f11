#!/bin/bash
# Makes reproduce-cpu-five-seeds' oracle again on a machine that does not have it: its dataset and detector
# stages' own commands (run/stages/dataset.json and detector.json), in RUN, then each product checked against
# the SHA-256 the stage markers record. Both trainings are deterministic on a machine of one type.
set -e
RUN=${RUN:?set RUN to an empty folder for the oracle}
STAGES=$(cd "$(dirname "$0")/../2026-12-24-reproduce-cpu-five-seeds/run/stages" && pwd)
mkdir -p "$RUN" && cd "$RUN"
export LP_NUM_THREADS=2
# The run was made on an AVX2 CPU (Zen 3): numpy, torch and oneDNN held there (no-ops on such a CPU; on one
# with AVX-512 the dataset then comes out the run's, the detector still not: simd-levels).
export NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR" ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2
check() { python - "$STAGES/$1.json" <<'PY'
import hashlib, json, sys
products = json.load(open(sys.argv[1]))["products"]
for path, sha in products.items():
    got = hashlib.sha256(open(path, "rb").read()).hexdigest()
    print(("same " if got == sha else "DIFFERENT ") + path + " " + got)
    if got != sha:
        sys.exit(2)
PY
}
python -c "import json, sys; sys.exit(json.load(open('dataset/dataset.json')).get('complete') is not True)" 2>/dev/null \
  || berrydata collect --recipe paper --out dataset --quiet  # a cut collection resumes
check dataset
if [ ! -f detector/.done ]; then  # a cut training goes on from its last.pt, as the runner does
  if [ -f detector/last.pt ]; then berrydet train dataset --out detector --config yolov2 --width 0.5 --epochs 6 --quiet --resume
  else berrydet train dataset --out detector --config yolov2 --width 0.5 --epochs 6 --quiet; fi
  touch detector/.done
fi
check detector
