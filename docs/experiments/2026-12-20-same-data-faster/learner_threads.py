"""Detector-rewarded training steps/s with one actor process and the learner at 1 torch thread (what berryrl
train gives it on 2 cores: cores - actors) or at 2 (the two processes then share the cores), after a
100-step warm-up, 25-step episodes, no validation.

    python learner_threads.py DETECTOR THREADS [STEPS]
"""
import csv
import functools
import sys
import tempfile
from pathlib import Path

import torch


def main():
    from berryrl import ddpg
    from berryrl.env import ViewpointEnv

    detector, threads = sys.argv[1], int(sys.argv[2])
    steps = int(sys.argv[3]) if len(sys.argv) > 3 else 700
    set_threads = torch.set_num_threads
    ddpg.torch.set_num_threads = lambda n: set_threads(threads if n == 1 else n)  # the learner's count
    cfg = ddpg.preset("berry", warmup=100)
    make_env = functools.partial(ViewpointEnv, detector, image_size=64, observe_confidence=True, max_steps=25,
                                 oracle_size=320)
    with tempfile.TemporaryDirectory() as d:
        ddpg.train(make_env, cfg, steps, d, seed=0, parallel=True, actors=1, checkpoint_every=10 ** 9,
                   validate_episodes=0, progress=False)
        rows = [r for r in csv.DictReader(open(Path(d) / "progress.csv")) if int(r["step"]) > 100]
    a, b = rows[0], rows[-1]
    print(f"learner threads {threads}: {(int(b['step']) - int(a['step'])) / (float(b['wall']) - float(a['wall'])):.2f} steps/s")


if __name__ == "__main__":
    main()
