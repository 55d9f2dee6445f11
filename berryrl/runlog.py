"""A training run's log: the one owner of ``progress.csv``, ``validation.csv`` and ``returns.png``.

``progress.csv``: one row per finished training episode (episode, step, return, length, first_reward,
terminated, wall, updates), flushed as it ends, so a live run can be watched. ``validation.csv``: one
row per validation (step, mean_return, mean_steps_to_reward, share_without_reward). ``returns.png``:
the episode returns against environment steps with their moving average, redrawn at each checkpoint.

The log's state (``state_dict``) travels in each agent checkpoint; a resumed run starts its log from
the checkpoint's state (the files are rewritten from it: episodes after the checkpoint are dropped),
never by reading its own CSV files back.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from berrydata.atomic import atomic_open

from .episode import Episode

__all__ = ["RunLog", "PROGRESS_HEADER", "VALIDATION_HEADER", "plot_returns"]

PROGRESS_HEADER = ["episode", "step", "return", "length", "first_reward", "terminated", "wall", "updates"]
VALIDATION_HEADER = ["step", "mean_return", "mean_steps_to_reward", "share_without_reward"]


def _progress_row(r: list) -> list:
    episode, step, ret, length, first, term, wall, updates = r
    return [episode, step, f"{ret:.4f}", length, first, term, f"{wall:.2f}", updates]


def _validation_row(r: list) -> list:
    step, ret, steps, share = r
    return [step, f"{ret:.4f}", f"{steps:.3f}", f"{share:.3f}"]


class RunLog:
    """``episode(...)`` per finished episode, ``validation(...)`` per validation, ``checkpoint()`` at
    each checkpoint (flush, redraw), ``state_dict()`` for the checkpoint, ``close()`` at the end."""

    def __init__(self, out, state: dict | None = None):
        self.out = Path(out)
        state = state or {}
        self.episodes: list[list] = [list(r) for r in state.get("episodes", [])]
        self.validations: list[list] = [list(r) for r in state.get("validation", [])]
        b = state.get("best_return")
        self.best_return = -math.inf if b is None else float(b)
        self._f = open(self.out / "progress.csv", "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(PROGRESS_HEADER)
        self._w.writerows(_progress_row(r) for r in self.episodes)
        self._f.flush()
        vpath = self.out / "validation.csv"
        if self.validations:
            with atomic_open(vpath, "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(VALIDATION_HEADER)
                w.writerows(_validation_row(r) for r in self.validations)
        else:
            vpath.unlink(missing_ok=True)

    def episode(self, ep: Episode, step: int, wall: float, updates: int) -> None:
        r = [ep.episode, step, float(ep.ret), ep.length, ep.first_reward, bool(ep.terminated), float(wall), int(updates)]
        self.episodes.append(r)
        self._w.writerow(_progress_row(r))
        self._f.flush()  # a live run's progress.csv is readable episode by episode

    def validation(self, step: int, v: dict) -> bool:
        """Log a validation result (``ddpg.validate``'s dict); True when it is the best return so far."""
        r = [int(step), float(v["mean_return"]), float(v["mean_steps_to_reward"]), float(v["share_without_reward"])]
        self.validations.append(r)
        path = self.out / "validation.csv"
        new = not path.exists()
        with open(path, "a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(VALIDATION_HEADER)
            w.writerow(_validation_row(r))
        if r[1] > self.best_return:
            self.best_return = r[1]
            return True
        return False

    def recent_return(self, n: int = 20) -> float:
        """Mean return of the last ``n`` episodes (nan before the first)."""
        return float(np.mean([r[2] for r in self.episodes[-n:]])) if self.episodes else float("nan")

    def checkpoint(self) -> None:
        self._f.flush()
        plot_returns([r[1] for r in self.episodes], [r[2] for r in self.episodes], self.out / "returns.png")

    def state_dict(self) -> dict:
        return {"episodes": [list(r) for r in self.episodes], "validation": [list(r) for r in self.validations],
                "best_return": self.best_return if math.isfinite(self.best_return) else None}

    def close(self) -> None:
        self._f.close()


def plot_returns(steps, returns, path, window: int = 20) -> None:
    """Episode returns against environment steps, with their moving average over ``window`` episodes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    if len(returns):
        steps, rets = np.asarray(steps), np.asarray(returns, float)
        ax.plot(steps, rets, ".", ms=2, alpha=0.35, label="episode return")
        k = min(window, len(rets))
        ma = np.convolve(rets, np.ones(k) / k, mode="valid")
        ax.plot(steps[k - 1:], ma, "-", lw=2, label=f"moving average ({k} episodes)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("return")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    with atomic_open(path) as f:
        fig.savefig(f, format="png", dpi=120)
