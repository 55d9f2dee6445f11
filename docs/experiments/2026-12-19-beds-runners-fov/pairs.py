"""Two commands timed as whole processes, in turn (A B A B ...), after one warm-up run of each: the
median wall time of each and the median of the ratios A/B pair by pair (a drift of the machine's speed
falls on both commands of a pair alike).

    python pairs.py --runs 5 'COMMAND A' 'COMMAND B'

Each command runs through the shell, its output thrown away.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time


def wall(cmd: str) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, shell=True, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    wall(args.a), wall(args.b)  # warm-up: caches, compiled shaders
    pairs = [(wall(args.a), wall(args.b)) for _ in range(args.runs)]
    a, b = [p[0] for p in pairs], [p[1] for p in pairs]
    print(f"A: {args.a}\nB: {args.b}")
    print(f"pairs: {', '.join(f'{x:.2f}/{y:.2f}' for x, y in pairs)} s")
    print(f"A wall s median {statistics.median(a):.2f}; B wall s median {statistics.median(b):.2f}; "
          f"A/B median of pairs {statistics.median(x / y for x, y in pairs):.3f} "
          f"(min {min(x / y for x, y in pairs):.3f}, max {max(x / y for x, y in pairs):.3f})")


if __name__ == "__main__":
    main()
