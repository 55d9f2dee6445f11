"""Whole collections of 2 and 16 plants (20 views each, 2 workers, gl) of each recipe, from each checkout,
in turn, for some rounds: each further plant's cost (the 16 plants' wall time less the 2 plants', over 14)
per recipe and checkout; each round's ratios (a recipe's to the first recipe's, within a checkout; a
checkout's to the first checkout's, within a recipe), so that the machine's drifts fall on a round alike.

    python sizes_ab.py --rounds 3 paper field tabletop --checkouts OLD=/path/old NEW=/path/new

Each collection is its own process, ``python -m berrydata collect`` run from the checkout's folder.
"""

import argparse
import statistics
import subprocess
import sys
import time

ap = argparse.ArgumentParser()
ap.add_argument("recipes", nargs="+")
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--checkouts", nargs="+", required=True, help="NAME=FOLDER, the first is the base")
a = ap.parse_args()
checkouts = [c.split("=", 1) for c in a.checkouts]


def wall(folder, recipe, n):
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "berrydata", "collect", "--recipe", recipe, "--plants", str(n), "--renderer", "gl",
                    "--workers", "2", "--overwrite", "--out", f"/tmp/sizes-ab-{recipe}"], cwd=folder, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


per = {(c, r): [] for c, _ in checkouts for r in a.recipes}
for k in range(a.rounds):
    for name, folder in (checkouts if k % 2 == 0 else checkouts[::-1]):  # the order alternates by round
        for r in a.recipes:
            small, big = wall(folder, r, 2), wall(folder, r, 16)
            per[name, r].append((big - small) / 14)
            print(f"round {k}: {name} {r}: 2 plants {small:.2f} s, 16 plants {big:.2f} s, each further plant "
                  f"{per[name, r][-1]:.3f} s", flush=True)
base_c, base_r = checkouts[0][0], a.recipes[0]
for name, _ in checkouts:
    for r in a.recipes[1:]:
        x = [p / q for p, q in zip(per[name, r], per[name, base_r])]
        print(f"{name}: {r} / {base_r}, each further plant: median {statistics.median(x):.3f} ({', '.join(f'{v:.3f}' for v in x)})")
for name, _ in checkouts[1:]:
    for r in a.recipes:
        x = [p / q for p, q in zip(per[name, r], per[base_c, r])]
        print(f"{r}: {name} / {base_c}, each further plant: median {statistics.median(x):.3f} ({', '.join(f'{v:.3f}' for v in x)})")
