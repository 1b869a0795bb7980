"""Run and comparison figures: what each draws is the data it names."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from ibvs_sim.experiment.paper import TABLE5
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.experiment.summary import compare_summary
from ibvs_sim.plots.compare import (
    plot_compare_errors,
    plot_compare_indices,
    plot_compare_velocities,
    save_compare_plots,
)
from ibvs_sim.plots.episode import plot_alpha, plot_image_plane, plot_velocities, save_run_plots


@pytest.fixture(scope="module")
def runs() -> dict:
    sc = load_scenario("test1")
    return {c: run_scenario(sc, c, oracle=True, duration_s=1.2) for c in ("fampc", "ibvs")}


def _line(ax: plt.Axes, label: str):
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return line


def test_velocities_tell_commanded_from_measured(runs) -> None:
    tr = runs["fampc"]
    fig = plot_velocities(tr)
    try:
        for r, names in enumerate((("vx", "vy", "vz"), ("wx", "wy", "wz"))):
            ax = fig.axes[r]
            legend = [t.get_text() for t in ax.get_legend().get_texts()]
            assert "commanded" in legend and any(t.startswith("measured") for t in legend)
            for c, n in enumerate(names):
                cmd, meas = _line(ax, f"{n} commanded"), _line(ax, f"{n} measured")
                np.testing.assert_array_equal(cmd.get_ydata(), tr.twist_cmd[:, 3 * r + c])
                np.testing.assert_array_equal(meas.get_ydata(), tr.twist_measured[:, 3 * r + c])
                # distinguishable where they coincide: different width and opacity
                assert meas.get_linewidth() > 2 * cmd.get_linewidth()
                assert meas.get_alpha() < cmd.get_alpha()
    finally:
        plt.close(fig)


def test_image_plane_legend_names_the_start_and_goal_markers(runs) -> None:
    tr = runs["fampc"]
    fig = plot_image_plane(tr)
    try:
        ax = fig.axes[0]
        legend = ax.get_legend()
        texts = [t.get_text() for t in legend.get_texts()]
        entries = dict(zip(texts, legend.legend_handles, strict=True))
        assert {"p1", "p2", "p3", "p4", "output bounds"} <= set(entries)
        (start,) = [k for k in entries if k.startswith("start")]
        (goal,) = [k for k in entries if k.startswith("goal")]
        # the legend's markers are the ones drawn at the features' start and desired points
        assert entries[start].get_marker() == "x" and entries[goal].get_marker() == "o"
        starts = [ln for ln in ax.get_lines() if ln.get_marker() == "x" and len(ln.get_xdata())]
        goals = [ln for ln in ax.get_lines() if ln.get_marker() == "o" and len(ln.get_xdata())]
        np.testing.assert_allclose(
            [(ln.get_xdata()[0], ln.get_ydata()[0]) for ln in starts], tr.features_true[0]
        )
        np.testing.assert_allclose(
            [(ln.get_xdata()[0], ln.get_ydata()[0]) for ln in goals], tr.desired
        )
    finally:
        plt.close(fig)


def test_alpha_figure_gives_units_and_defines_s_and_m(runs) -> None:
    tr = runs["fampc"]
    fig = plot_alpha(tr)
    try:
        labels = [ax.get_ylabel() for ax in fig.axes]
        assert "(px)" in labels[1] and labels[1].startswith("S")
        assert "(px/s)" in labels[2] and labels[2].startswith("M")
        np.testing.assert_array_equal(fig.axes[1].get_lines()[0].get_ydata(), tr.S)
        caption = " ".join(t.get_text() for t in fig.texts)
        assert "S:" in caption and "M = |S(k) - S(k-1)| / Ts" in caption
    finally:
        plt.close(fig)


def test_alpha_figure_only_for_controllers_with_an_input_weight(runs, tmp_path: Path) -> None:
    assert np.all(np.isnan(runs["ibvs"].alpha))  # the classic law has no alpha
    names = {p.name for p in save_run_plots(runs["ibvs"], tmp_path / "ibvs")}
    assert "alpha.png" not in names and not (tmp_path / "ibvs" / "alpha.png").exists()
    assert "velocities.png" in names
    names = {p.name for p in save_run_plots(runs["fampc"], tmp_path / "fampc")}
    assert "alpha.png" in names


def test_comparison_figures_overlay_every_controller(runs, tmp_path: Path) -> None:
    fig = plot_compare_errors(runs, "test1")
    try:
        ax = fig.axes[0]
        assert ax.get_yscale() == "log"
        for name, label in (("fampc", "FAMPC"), ("ibvs", "classic IBVS")):
            tr = runs[name]
            d = tr.features_true - tr.desired[None]
            e = np.mean(np.hypot(d[..., 0], d[..., 1]), axis=1)
            np.testing.assert_allclose(_line(ax, label).get_ydata(), np.maximum(e, 1e-2))
    finally:
        plt.close(fig)
    fig = plot_compare_velocities(runs, "test1")
    try:
        assert len(fig.axes) == 6
        for j, ax in enumerate(fig.axes):
            np.testing.assert_array_equal(
                _line(ax, "classic IBVS").get_ydata(), runs["ibvs"].twist_cmd[:, j]
            )
    finally:
        plt.close(fig)
    results = {c: compare_summary(tr) for c, tr in runs.items()}
    fig = plot_compare_indices(results, "test1")
    try:
        axes = np.array(fig.axes).reshape(2, 4)  # ours above the paper's Table 5
        itae_ours = [b.get_height() for b in axes[0, 2].patches]
        assert itae_ours == pytest.approx([results["fampc"]["itae"], results["ibvs"]["itae"]])
        rt_paper = [b.get_height() for b in axes[1, 0].patches]
        assert rt_paper == pytest.approx([TABLE5["test1"]["fampc"]["rt_s"], 0.0])  # no paper IBVS
        assert not axes[1, 1].axison  # the paper has no 1 px settling time
    finally:
        plt.close(fig)
    paths = save_compare_plots(runs, results, "test1", tmp_path)
    assert sorted(p.name for p in paths) == [
        "compare_errors.png",
        "compare_indices.png",
        "compare_velocities.png",
    ]
    assert all(p.stat().st_size > 10_000 for p in paths)
    fig = plot_compare_indices(results, "visibility")  # no paper values: one row
    try:
        assert len(fig.axes) == 4
    finally:
        plt.close(fig)


def test_compare_plots_flag_writes_the_comparison_figures(tmp_path: Path, monkeypatch, capsys):
    import ibvs_sim.plots.episode
    from ibvs_sim.cli import main

    monkeypatch.setattr(ibvs_sim.plots.episode, "save_run_plots", lambda *a, **k: [])  # only these
    argv = ["compare", "test2", "--oracle", "--duration", "0.2", "--json"]
    assert main([*argv, "--plots", str(tmp_path)]) == 0
    capsys.readouterr()
    assert {p.name for p in tmp_path.glob("*.png")} == {
        "compare_errors.png",
        "compare_velocities.png",
        "compare_indices.png",
    }
