"""The tables of docs/experiments/2026-12-24-sb3-peers-pre-tanh.md, from the files in this folder, by the
functions of sb3-peers-truth's table.py (the same folder layout).

    python docs/experiments/2026-12-24-sb3-peers-pre-tanh/table.py
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("sb3_peers_truth_table", HERE.parent / "2026-12-20-sb3-peers-truth" / "table.py")
table = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(table)
table.HERE = HERE  # its runs() and stats() read this folder

if __name__ == "__main__":
    for title, f in (("every run", table.runs), ("against the baselines", lambda: table.stats("stats")),
                     ("against the peer", lambda: table.stats("stats-peers")),
                     ("sac: these five runs beside sb3-peers-truth's five", lambda: table.stats("stats-sac-both"))):
        try:
            print(f"## {title}\n\n{f()}\n")
        except (OSError, ValueError, KeyError) as e:
            print(f"## {title}\n\n(not measured yet: {e})\n")
