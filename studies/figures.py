"""What every study's figures share."""

from __future__ import annotations

from pathlib import Path


def save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` as a PNG (110 dpi, the project's figures) and close it; returns the
    path."""
    import matplotlib.pyplot as plt

    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
