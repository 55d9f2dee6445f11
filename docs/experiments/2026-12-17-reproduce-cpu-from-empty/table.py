"""The tables of 2026-12-17-reproduce-cpu-from-empty.md, from this record's files and those of
2026-12-17-reproduce-cpu-paper-30min (the same dataset, detector and baselines; the paper's agent
trained 30 minutes there, 25 here):

    python docs/experiments/2026-12-17-reproduce-cpu-from-empty/table.py
"""
import importlib.util
from pathlib import Path

HERE = Path(__file__).resolve().parent
PAPER_30 = HERE.parent / "2026-12-17-reproduce-cpu-paper-30min"
ONE_RUN = HERE.parent / "2026-12-17-reproduce-cpu-one-run"

spec = importlib.util.spec_from_file_location("one_run_table", ONE_RUN / "table.py")
one_run = importlib.util.module_from_spec(spec)
spec.loader.exec_module(one_run)

if __name__ == "__main__":
    one_run.main({"from empty, paper agent 25 min": HERE, "paper agent 30 min": PAPER_30},
                 paper_label="the paper's agent")
