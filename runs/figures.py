"""Figures shared by the reports (matplotlib, written to files)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def convergence_figure(history: list[dict], title: str, path: Path) -> None:
    """Best / mean / median fitness per generation of one run."""
    g = [h["generation"] for h in history]
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for key, style in (("best_fitness", "-"), ("median_fitness", "--"), ("mean_fitness", ":")):
        ax.plot(g, [h[key] for h in history], style, label=key.replace("_", " "))
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def band_plot(ax, curves: dict[str, np.ndarray], ylabel: str, title: str) -> None:
    """Median line and IQR band over runs (rows) per label; columns are generations."""
    for label, values in curves.items():
        if values.size == 0:
            continue
        g = np.arange(values.shape[1])
        q25, q50, q75 = np.nanpercentile(values, [25, 50, 75], axis=0)
        (line,) = ax.plot(g, q50, label=label)
        ax.fill_between(g, q25, q75, color=line.get_color(), alpha=0.25)
    ax.set_xlabel("generation")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
