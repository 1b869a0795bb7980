"""Writing matplotlib figures to a folder."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any


def save_figures(figs: Mapping[str, Any], out_dir: str | Path, dpi: int = 110) -> list[Path]:
    """Write each figure (file name -> figure) into ``out_dir`` (created) and close it.

    Returns:
        The paths written, in the order of ``figs``.
    """
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figs.items():
        path = out / name
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)
    return paths


__all__ = ["save_figures"]
