"""Plot of a discovery front: RMS error against shader op count, with optional reference forms."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from ..atomic import atomic_path
from .result import DiscoveryResult


def plot_front(
    result: DiscoveryResult,
    path: str | os.PathLike[str],
    *,
    references: Mapping[str, tuple[int, float]] | None = None,
    title: str = "discovery front",
) -> Path:
    """Write a PNG of the front (log error axis); ``references`` maps a label to (ops, error)."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    ops = [m.complexity for m in result.front]
    errors = [m.error for m in result.front]
    ax.step(ops, errors, where="post", color="0.6", lw=0.8)
    ax.plot(ops, errors, "o", color="tab:blue", label=f"front (seed {result.seed})")
    for label, (cost, error) in (references or {}).items():
        ax.plot([cost], [error], "s", ms=7, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("shader operations")
    ax.set_ylabel("RMS error")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)
