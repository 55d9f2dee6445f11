"""Figures: the paper's precision-recall curves."""

from __future__ import annotations

from pathlib import Path


def plot_pr(pr: dict, path: str | Path, title: str = "") -> None:
    """One curve per IoU criterion, confidence swept along each (as the paper's Figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5))
    cmap = plt.get_cmap("viridis")
    for i, t in enumerate(pr["ious"]):
        ax.plot(pr["recall"][i], pr["precision"][i], color=cmap(i / max(1, len(pr["ious"]) - 1)), label=f"IoU {t:.1f}")
    ax.set_xlabel("recall"), ax.set_ylabel("precision"), ax.set_xlim(0, 1), ax.set_ylim(0, 1.02)
    ax.set_title(title or "precision-recall")
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
