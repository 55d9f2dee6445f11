#!/bin/bash
# Checks an oracle made again by oracle.sh (RUN: its folder) against reproduce-cpu-five-seeds' run, where
# oracle.sh's byte checks cannot pass although the oracle is the run's:
# - dataset/dataset.json: the manifest records every plant parameter, and the plant's white_count and
#   white_scale came after the run. With those two keys taken out (they are at their defaults, which draw
#   no berry), its SHA-256 must be the run's; the three COCO files must be the run's bytes as they are.
# - detector/best.pt: trained in one go, where the run's was cut after its fourth epoch and resumed, so
#   the file has other bytes (the record's "Why the checkpoint's bytes differ"). Its results.csv must be the run's (no wall times)
#   and its evaluation on the test split (the stage's own command) must write the run's metrics.json and
#   pr_curve.csv byte for byte: every detection's score on 1400 images is then the run's.
# Prints the best.pt's SHA-256 to give run.sh as ORACLE_SHA; exit 2 on any difference.
set -e
RUN=${RUN:?set RUN to oracle.sh\'s folder}
REC=$(cd "$(dirname "$0")/../2026-12-24-reproduce-cpu-five-seeds/run" && pwd)
ORIG=$(cd "$(dirname "$0")/../2026-12-22-oracle-metrics/det-yolov2" && pwd)
cd "$RUN"
export LP_NUM_THREADS=2
export NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR" ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2
python - "$REC/stages/dataset.json" <<'PY'
import hashlib, json, sys
products = json.load(open(sys.argv[1]))["products"]
for path, sha in products.items():
    raw = open(path, "rb").read()
    if path.endswith("dataset.json"):
        d = json.loads(raw)
        plant = d["recipe"]["plant"]
        assert plant.pop("white_count") == [0.0, 0.0] and "white_scale" in plant, "white berries are drawn"
        plant.pop("white_scale")
        raw = json.dumps(d, indent=2).encode()
    got = hashlib.sha256(raw).hexdigest()
    print(("same " if got == sha else "DIFFERENT ") + path)
    if got != sha:
        sys.exit(2)
PY
cmp <(cut -d, -f1-10 detector/results.csv) <(cut -d, -f1-10 "$ORIG/results.csv") || { echo "DIFFERENT detector/results.csv"; exit 2; }
echo "same detector/results.csv (every loss and validation column)"
[ -f detector/eval/metrics.json ] || berrydet eval detector/best.pt dataset --split test --out detector/eval
for f in metrics.json pr_curve.csv; do
  cmp -s detector/eval/$f "$REC/detector/eval/$f" || { echo "DIFFERENT detector/eval/$f"; exit 2; }
  echo "same detector/eval/$f"
done
echo "ORACLE_SHA=$(sha256sum detector/best.pt | cut -d' ' -f1)"
