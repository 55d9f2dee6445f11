"""The tables of 2026-12-17-reproduce-cpu-paper-30min.md, from this record's files and those of
2026-12-17-reproduce-cpu-one-run (the same dataset and detector, the paper's agent 8 minutes with the
paper preset):

    python docs/experiments/2026-12-17-reproduce-cpu-paper-30min/table.py
"""
import importlib.util
from pathlib import Path

HERE = Path(__file__).resolve().parent
ONE_RUN = HERE.parent / "2026-12-17-reproduce-cpu-one-run"

spec = importlib.util.spec_from_file_location("one_run_table", ONE_RUN / "table.py")
one_run = importlib.util.module_from_spec(spec)
spec.loader.exec_module(one_run)

if __name__ == "__main__":
    one_run.main({"paper agent 30 min, modern preset": HERE, "one run (paper preset, 8 min)": ONE_RUN},
                 paper_label="the paper's agent")
