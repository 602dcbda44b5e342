"""Writing matplotlib figures: atomically, closed afterwards, format from the extension."""

from __future__ import annotations

import os
from pathlib import Path

# No matplotlib.use() here: a library must not choose the backend (a notebook's inline backend
# would be switched off); matplotlib picks a headless one by itself where there is no display.
import matplotlib.pyplot as plt


def save_figure(fig: plt.Figure, path: str | os.PathLike[str], *, dpi: int = 110) -> Path:
    """Save ``fig`` to ``path`` (temp file, then rename) and close it."""
    from ..atomic import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", dpi=dpi)
    plt.close(fig)
    return path
