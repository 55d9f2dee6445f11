"""Figures: the training curves (``results.png``) and the paper's precision-recall curves.

Drawn on a bare ``matplotlib.figure.Figure`` (pyplot is never imported, so a caller's backend and open
figures are left alone) and written atomically (``berrydata.atomic``).
"""

from __future__ import annotations

from pathlib import Path

from berrydata.atomic import atomic_open

__all__ = ["plot_history", "plot_pr"]


def _save(fig, path: str | Path, dpi: int) -> None:
    with atomic_open(path) as f:
        fig.savefig(f, format="png", dpi=dpi)


def plot_history(history: list[dict], path: str | Path) -> None:
    """Training loss terms and validation AP per epoch (the rows of ``results.csv``)."""
    from matplotlib.figure import Figure

    ep = [h["epoch"] for h in history]
    fig = Figure(figsize=(10, 4))
    ax = fig.subplots(1, 2)
    for k in ("loss", "coord", "obj", "noobj", "cls"):
        ax[0].plot(ep, [h[k] for h in history], label=k)
    ax[0].set_xlabel("epoch"), ax[0].set_ylabel("train loss / image"), ax[0].set_yscale("log"), ax[0].legend()
    for k in ("val_AP", "val_AP50", "val_ripe_AP50"):
        ax[1].plot(ep, [h[k] for h in history], label=k.replace("val_", ""))
    ax[1].set_xlabel("epoch"), ax[1].set_ylabel("validation"), ax[1].set_ylim(0, 1), ax[1].legend()
    fig.tight_layout()
    _save(fig, path, 100)


def plot_pr(pr: dict, path: str | Path, title: str = "") -> None:
    """One curve per IoU criterion, confidence swept along each (as the paper's Figure)."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6, 5))
    ax = fig.subplots()
    cmap = colormaps["viridis"]
    for i, t in enumerate(pr["ious"]):
        ax.plot(pr["recall"][i], pr["precision"][i], color=cmap(i / max(1, len(pr["ious"]) - 1)), label=f"IoU {t:.1f}")
    ax.set_xlabel("recall"), ax.set_ylabel("precision"), ax.set_xlim(0, 1), ax.set_ylim(0, 1.02)
    ax.set_title(title or "precision-recall")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    _save(fig, path, 110)
