"""``compare --seeds N``: different noise per seed, the same per controller, the JSON keys."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from scipy import stats as sps

from ibvs_sim.cli import main
from ibvs_sim.experiment.runner import run_scenario
from ibvs_sim.experiment.scenario import load_scenario
from ibvs_sim.studies.seeded import SEEDED_METRICS, run_seeds, seed_list, seeded_summary

DUR = "0.4"


def test_seeds_really_change_the_noise_and_a_seed_repeats() -> None:
    sc = load_scenario("test1")
    a = run_scenario(sc, "fampc", oracle=True, seed=3, duration_s=0.4)
    b = run_scenario(sc, "fampc", oracle=True, seed=4, duration_s=0.4)
    a2 = run_scenario(sc, "fampc", oracle=True, seed=3, duration_s=0.4)
    noise_a = a.features - a.features_true
    noise_b = b.features - b.features_true
    # (the measured features lag one period, so the difference also holds motion; the
    # two seeds move alike, so what differs between them is the noise)
    assert not np.allclose(noise_a, noise_b)
    assert np.nanstd(noise_a - noise_b) > 0.05  # two 0.1 px draws: about 0.14 px
    np.testing.assert_array_equal(a.features, a2.features)


def test_every_controller_meets_the_same_seeds_in_order() -> None:
    calls: list[tuple[str, int]] = []

    def fake(scenario: Any, c: str, oracle: Any, seed: int, dur: Any) -> dict[str, Any]:
        calls.append((c, seed))
        return {"seed": seed, "mse": float(seed), "controller": c}

    runs = run_seeds(load_scenario("test1"), ["a", "b"], seed_list(7, 3), run=fake)
    assert sorted(calls) == sorted((c, s) for c in "ab" for s in (7, 8, 9))
    assert [r["seed"] for r in runs["a"]] == [7, 8, 9] == [r["seed"] for r in runs["b"]]


def _compare_json(capsys: pytest.CaptureFixture[str], *extra: str) -> dict[str, Any]:
    argv = ["compare", "test2", "--oracle", "--duration", DUR, "--seeds", "3", "--json", *extra]
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_compare_seeds_json_keys_and_values(capsys: pytest.CaptureFixture[str]) -> None:
    out = _compare_json(capsys, "--workers", "2", "--seed", "10", "--reference", "mpc-l")
    assert out["seeds"] == [10, 11, 12] and out["reference"] == "mpc-l"
    assert out["features"] == "oracle"
    ctrls = out["controllers"]
    assert set(ctrls) == {"mpc-l", "mpc-h", "fampc", "ibvs"}
    for c, s in ctrls.items():
        for m in SEEDED_METRICS:
            assert f"{m}_mean" in s and f"{m}_ci95" in s and f"{m}_undefined" in s
        itae = [r["itae"] for r in out["runs"][c]]
        assert [r["seed"] for r in out["runs"][c]] == [10, 11, 12]
        assert s["itae_mean"] == pytest.approx(np.mean(itae))
        lo, hi = sps.t.interval(0.95, 2, loc=np.mean(itae), scale=sps.sem(itae))
        assert s["itae_ci95"] == pytest.approx((hi - lo) / 2)
    assert set(out["paired"]) == {"mpc-h", "fampc", "ibvs"}
    pr = out["paired"]["fampc"]
    assert pr["reference"] == "mpc-l" and pr["other"] == "fampc"
    ref = [r["itae"] for r in out["runs"]["mpc-l"]]
    oth = [r["itae"] for r in out["runs"]["fampc"]]
    assert pr["itae"]["mean_diff"] == pytest.approx(np.mean(np.subtract(oth, ref)))
    assert pr["itae"]["p_ttest"] == pytest.approx(sps.ttest_rel(oth, ref).pvalue)
    # 0.4 s is too short to settle: every settle time is undefined, and it is counted
    assert ctrls["fampc"]["settle_s_undefined"] == 3 and ctrls["fampc"]["settle_s_n"] == 0
    assert pr["settle_s"]["n"] == 0 and pr["settle_s"]["undefined_other"] == 3


def test_compare_seeds_text_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "test1", "--oracle", "--duration", DUR, "--seeds", "2",
                 "--workers", "1"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "2 noise seeds (oracle features)" in text
    assert "paired differences (other - fampc)" in text


def test_seeded_summary_refuses_an_unknown_reference() -> None:
    with pytest.raises(ValueError, match="reference"):
        seeded_summary("x", {"a": []}, [], "b", oracle=True)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--seeds", "0"], "--seeds"),
        (["--seeds", "2", "--reference", "nmpc"], "--reference 'nmpc' is not compared"),
        (["--seeds", "2", "--reference", "nope"], "unknown controller"),
        (["--seeds", "2", "--workers", "0"], "--workers"),
        (["--seeds", "2", "--record", "x.rrd"], "not with --seeds"),
        (["--seeds", "2", "--video", "x.mp4"], "not with --seeds"),
        (["--workers", "2"], "give --seeds N too"),
    ],
)
def test_compare_seeds_bad_input_is_one_line(
    extra: list[str], needle: str, tmp_path: Any, monkeypatch: pytest.MonkeyPatch, capsys: Any
) -> None:
    import ibvs_sim.studies.seeded

    def forbidden(*a: object, **k: object) -> None:
        raise AssertionError("work started")

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(ibvs_sim.studies.seeded, "run_seeds", forbidden)
    try:
        code = main(["compare", "test1", "--oracle", *extra])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ibvs-sim: error: ") and needle in err[0], err


def test_without_fampc_the_first_controller_is_the_reference(capsys) -> None:
    """``--reference`` defaults to fampc where it runs, else to the first controller (it
    used to refuse a --reference the user never gave)."""
    out = _compare_json(capsys, "--controllers", "ibvs", "mpc-h")
    assert out["reference"] == "ibvs" and set(out["paired"]) == {"mpc-h"}
    assert main(["compare", "test2", "--oracle", "--duration", DUR, "--seeds", "2",
                 "--controllers", "mpc-h", "fampc", "--json"]) == 0  # fmt: skip
    assert json.loads(capsys.readouterr().out)["reference"] == "fampc"
