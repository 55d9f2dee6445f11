#!/usr/bin/env bash
# The validation shared with a worker process against the validation in the learner alone (2026-12-25).
# Run from the repository root, alone on the machine: bash docs/experiments/2026-12-25-validation-workers/run.sh
set -euo pipefail
R=docs/experiments/2026-12-25-validation-workers
W=${W:-/tmp/validation-workers}
mkdir -p "$W"
export LP_NUM_THREADS=2
python $R/stand_in.py "$W/stand_in.pt"
python bench/validation.py --envs 8 --workers 1 --repeats 3 > $R/validation_truth.txt
python bench/validation.py --detector "$W/stand_in.pt" --oracle-size 320 --envs 8 --workers 1 --repeats 3 > $R/validation_detector.txt
python $R/trainings.py "$W/stand_in.pt" "$W/runs" --rounds 2 > $R/trainings.txt
python $R/validation_gaps.py "$W/runs" > $R/validation_gaps.txt
# the small files of trainings.py's runs are kept in agents/ (their config.json, progress.csv, validation.csv)
