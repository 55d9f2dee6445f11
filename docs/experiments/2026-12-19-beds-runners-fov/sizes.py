"""Whole collections of 2 and 16 plants (20 views each, 2 workers, gl) of each recipe, in turn, three
rounds: a collection's start-up cost and each further plant's, per recipe; each round's ratios of the
further plants' cost to the paper recipe's (the machine's drifts fall on one round alike). Run from a
checkout of the code:

    python sizes.py --rounds 3 paper field tabletop
"""

import argparse
import statistics
import subprocess
import time

ap = argparse.ArgumentParser()
ap.add_argument("recipes", nargs="+")
ap.add_argument("--rounds", type=int, default=3)
a = ap.parse_args()


def wall(recipe, n):
    t = time.perf_counter()
    subprocess.run(f"python -m berrydata collect --recipe {recipe} --plants {n} --renderer gl --workers 2 --overwrite "
                   f"--out /tmp/sizes-{recipe}", shell=True, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


ratios = {r: [] for r in a.recipes}
for k in range(a.rounds):
    per_plant = {}
    for r in a.recipes:
        small, big = wall(r, 2), wall(r, 16)
        per_plant[r] = (big - small) / 14
        print(f"round {k}: {r}: 2 plants {small:.2f} s, 16 plants {big:.2f} s, each further plant {per_plant[r]:.3f} s, "
              f"16 plants per image {big / 320 * 1e3:.1f} ms", flush=True)
    for r in a.recipes:
        ratios[r].append(per_plant[r] / per_plant[a.recipes[0]])
for r in a.recipes:
    print(f"{r} / {a.recipes[0]}, each further plant: median {statistics.median(ratios[r]):.3f} "
          f"({', '.join(f'{x:.3f}' for x in ratios[r])})")
