"""Maps of a workspace analysis (PNG, matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from ibvs_sim.experiment.workspace import DIRECTION_NAMES, BranchMap, WorkspaceResult


def _direction_name(deg: float) -> str:
    return DIRECTION_NAMES.get(float(deg) % 360.0, f"{deg:g} deg")


def plot_branch_map(
    res: WorkspaceResult,
    bm: BranchMap,
    values: NDArray[np.float64],
    title: str,
    colour_label: str,
    path: Path,
    contour: float | None = None,
) -> Path:
    """One map per (tilt, direction): ``values`` over depth (rows) x roll (columns).

    Unreachable poses are grey; ``contour`` draws one level (e.g. 2x the threshold).
    """
    g = res.grid
    nD, nT, _, _ = g.shape
    fig, axes = plt.subplots(
        nT, nD, figsize=(2.6 * nD + 1.2, 1.9 * nT + 0.8), sharex=True, sharey=True, squeeze=False
    )
    finite = values[np.isfinite(values)]
    vmax = float(finite.max()) if finite.size else 1.0
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("0.8")
    extent = (g.rolls_deg[0], g.rolls_deg[-1], g.depths_m[0], g.depths_m[-1])
    im = None
    for a in range(nD):
        for b in range(nT):
            ax = axes[b, a]
            v = np.ma.masked_invalid(values[a, b])
            im = ax.imshow(
                v, origin="lower", aspect="auto", extent=extent, cmap=cmap, vmin=0.0, vmax=vmax
            )
            if contour is not None and np.isfinite(values[a, b]).sum() > 3:
                ax.contour(
                    g.rolls_deg,
                    g.depths_m,
                    np.nan_to_num(values[a, b]),
                    levels=[contour],
                    colors="r",
                    linewidths=1.0,
                )
            if b == 0:
                ax.set_title(f"toward tag {_direction_name(g.directions_deg[a])}", fontsize=9)
            if a == 0:
                ax.set_ylabel(f"tilt {g.tilts_deg[b]:g} deg\ndepth m", fontsize=8)
            if b == nT - 1:
                ax.set_xlabel("roll about optical axis, deg", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle(f"{title}\nbranch {bm.label}; grey: unreachable", fontsize=10)
    fig.colorbar(im, ax=axes, shrink=0.8, label=colour_label)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def save_workspace_plots(res: WorkspaceResult, out: Path, branch: int = 0) -> list[Path]:
    """``manipulability.png`` and ``joint_margin.png`` of one branch into ``out``."""
    if not res.branches:
        return []
    bm = res.branches[branch]
    thr = res.threshold
    return [
        plot_branch_map(
            res,
            bm,
            bm.manipulability / thr,
            "manipulability / IK threshold (red: 2x)",
            "manipulability / threshold",
            out / "manipulability.png",
            contour=2.0,
        ),
        plot_branch_map(
            res,
            bm,
            bm.margin_rad,
            "smallest joint-limit margin",
            "rad",
            out / "joint_margin.png",
        ),
    ]
