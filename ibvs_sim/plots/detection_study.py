"""The figure of the detection-under-motion study (:mod:`ibvs_sim.experiment.detection_study`)."""

from __future__ import annotations

from typing import Any

import numpy as np


def figure(results: dict[str, Any], path: str) -> None:
    """Detection rate (top) and median / p95 corner error (bottom) against speed, one
    line per exposure, a column per backend and readout; written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = results["rows"]
    backends = list(dict.fromkeys(r["backend"] for r in rows))
    readouts = sorted({r["readout_s"] for r in rows})
    exposures = sorted({r["exposure_s"] for r in rows})
    cols = [(b, ro) for b in backends for ro in readouts]
    fig, axes = plt.subplots(
        2, len(cols), figsize=(3.4 * len(cols), 5.6), sharex=True, sharey="row", squeeze=False
    )
    colours = plt.get_cmap("viridis")(np.linspace(0.0, 0.85, len(exposures)))
    for j, (b, ro) in enumerate(cols):
        for colour, ex in zip(colours, exposures, strict=True):
            sel = sorted(
                (
                    r
                    for r in rows
                    if r["backend"] == b and r["readout_s"] == ro and r["exposure_s"] == ex
                ),
                key=lambda r: r["speed"],
            )
            s = [r["speed"] for r in sel]
            label = f"exposure {1e3 * ex:g} ms"
            axes[0, j].plot(s, [r["rate"] for r in sel], "o-", color=colour, label=label)
            med = [np.nan if r["median_px"] is None else r["median_px"] for r in sel]
            p95 = [np.nan if r["p95_px"] is None else r["p95_px"] for r in sel]
            axes[1, j].plot(s, med, "o-", color=colour, label=f"{label}, median")
            axes[1, j].plot(s, p95, "s--", color=colour, alpha=0.7, label=f"{label}, p95")
        axes[0, j].set_title(f"{b}, readout {1e3 * ro:g} ms", fontsize=10)
        axes[1, j].set_xlabel("speed (m/s and rad/s)")
        axes[0, j].set_ylim(-0.02, 1.02)
        axes[1, j].set_yscale("log")
        axes[0, j].grid(alpha=0.3)
        axes[1, j].grid(alpha=0.3, which="both")
    axes[0, 0].set_ylabel("detection rate")
    axes[1, 0].set_ylabel("corner error (px)")
    axes[0, -1].legend(fontsize=7, loc="lower left")
    axes[1, 0].legend(fontsize=6, loc="upper left", ncol=2)
    n = results["config"]["views"]
    fig.suptitle(f"Detection under motion ({n} random views per point)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["figure"]
