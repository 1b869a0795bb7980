"""Horizon prediction: the stacked matrices (Eq. 13-14) and the fast per-point predictor.

Oracles: a step-by-step rollout of the discrete model (Eq. 10); the dense reference
(linearize + ZOH by expm + Eq. 14) for the fast predictor; an exact free-flying camera
for the prediction quality with and without depth propagation.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ibvs_sim.control.prediction import HorizonPredictor, prediction_matrices, stack_phi
from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import make_T, so3_exp
from ibvs_sim.core.model import linearize, zoh
from ibvs_sim.core.tag_geometry import R_TAG_CV_UPRIGHT, corners_in_tag
from ibvs_sim.experiment.freeflyer import FreeFlyingCamera

K = PAPER_INTRINSICS
seeds = st.integers(min_value=0, max_value=2**32 - 1)


@settings(max_examples=60, deadline=None)
@given(seed=seeds, Np=st.integers(1, 12), data=st.data())
def test_stacked_prediction_equals_rollout(seed: int, Np: int, data: st.DataObject) -> None:
    Nc = data.draw(st.integers(1, Np))
    rng = np.random.default_rng(seed)
    n, m, ny = 5, 3, 2
    A = np.eye(n) + 0.2 * rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    Md = rng.normal(size=n)
    C = rng.normal(size=(ny, n))
    x0 = rng.normal(size=n)
    u_prev = rng.normal(size=m)
    U = rng.normal(size=(Nc, m))
    F, G, Phi, Gamma = prediction_matrices(A, B, Md, Np, Nc, C)
    assert F.shape == (ny * Np, n) and G.shape == (ny * Np, m)
    assert Phi.shape == (ny * Np, m * Nc) and Gamma.shape == (ny * Np,)
    Y = F @ x0 + G @ u_prev + Phi @ U.reshape(-1) + Gamma
    x, u, ref = x0.copy(), u_prev.copy(), []
    for i in range(Np):
        if i < Nc:
            u = u + U[i]  # Eq. 12: du = 0 beyond the control horizon
        x = A @ x + B @ u + Md
        ref.append(C @ x)
    assert np.allclose(Y, np.concatenate(ref), rtol=1e-10, atol=1e-9)


def test_phi_is_block_toeplitz_in_the_step_responses() -> None:
    rng = np.random.default_rng(1)
    A, B, Md = np.eye(4) + 0.1 * rng.normal(size=(4, 4)), rng.normal(size=(4, 6)), np.zeros(4)
    _, G, Phi, _ = prediction_matrices(A, B, Md, 7, 3)
    assert np.allclose(Phi, stack_phi(G.reshape(7, 4, 6), 3))
    assert np.allclose(prediction_matrices(A, B, Md, 7, 1)[2], G)
    with pytest.raises(ConfigError, match="Nc"):
        prediction_matrices(A, B, Md, 3, 4)
    with pytest.raises(ConfigError, match="Np"):
        prediction_matrices(A, B, Md, 0, 1)


def _state(rng: np.random.Generator, speed: float = 0.3) -> tuple[np.ndarray, ...]:
    Z = rng.uniform(0.2, 1.0, 4)
    p = np.column_stack([rng.uniform(40, 600, 4), rng.uniform(30, 450, 4)])
    return p, Z, rng.uniform(-speed, speed, 6)


def _dense_reference(
    p: np.ndarray, Z: np.ndarray, u_prev: np.ndarray, propagate: bool, Np: int, Nc: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lin = linearize(p, Z, u_prev, K, propagate_depth=propagate)
    Ak, Bk, Mk = zoh(lin.A_J, lin.B_J, lin.K, 0.04)
    C = np.eye(lin.A_J.shape[0])[:8]
    F, G, Phi, Gamma = prediction_matrices(Ak, Bk, Mk, Np, Nc, C)
    return G, F @ lin.x_op + G @ u_prev + Gamma, Phi


@settings(max_examples=40, deadline=None)
@given(
    seed=seeds,
    propagate=st.booleans(),
    path=st.sampled_from([None, "horizon-series", "step-series", "expm"]),
)
def test_fast_predictor_equals_dense_reference(
    seed: int, propagate: bool, path: str | None
) -> None:
    rng = np.random.default_rng(seed)
    p, Z, u_prev = _state(rng)
    pred = HorizonPredictor(K, 0.04, 10, propagate_depth=propagate)
    G, Y0 = pred.predict(p, Z, u_prev, force=path)
    G_ref, Y0_ref, Phi_ref = _dense_reference(p, Z, u_prev, propagate, 10, 3)
    assert np.allclose(G.reshape(80, 6), G_ref, rtol=1e-9, atol=1e-7)
    assert np.allclose(Y0.reshape(-1), Y0_ref, rtol=1e-11, atol=1e-7)
    assert np.allclose(stack_phi(G, 3), Phi_ref, rtol=1e-9, atol=1e-7)


def test_predictor_switches_to_exact_paths_for_fast_dynamics() -> None:
    rng = np.random.default_rng(5)
    pred = HorizonPredictor(K, 0.04, 10)
    p, Z, _ = _state(rng)
    for u, Zs, path in (
        (np.array([0, 0, 0.05, 0, 0, 0.01]), Z, "horizon-series"),
        (np.array([0, 0, 0.3, 0, 0, 0.3]), np.full(4, 0.1), "step-series"),
        (np.array([0, 0, 3.0, 0, 0, 3.0]), np.full(4, 0.05), "expm"),
    ):
        G, Y0 = pred.predict(p, Zs, u)
        assert pred.last_path == path
        G_ref, Y0_ref, _ = _dense_reference(p, Zs, u, False, 10, 1)
        assert np.allclose(G.reshape(80, 6), G_ref, rtol=1e-9, atol=1e-7)
        assert np.allclose(Y0.reshape(-1), Y0_ref, rtol=1e-10, atol=1e-6)
    with pytest.raises(ConfigError, match="force"):
        pred.predict(p, Z, np.zeros(6), force="taylor")


def _camera(rng: np.random.Generator) -> FreeFlyingCamera:
    while True:
        t = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.08, 0.08), rng.uniform(0.25, 0.6)])
        R = R_TAG_CV_UPRIGHT @ so3_exp(rng.uniform(-0.3, 0.3, 3))
        cam = FreeFlyingCamera(corners_in_tag(0.1), make_T(R, t))
        f = cam.features()
        if np.all((f > [40, 30]) & (f < [600, 450])):
            return cam


def _horizon_error(cam: FreeFlyingCamera, u: np.ndarray, pred: HorizonPredictor) -> float:
    """Largest feature error (px) of the prediction over the horizon against the exact motion."""
    _, Y0 = pred.predict(cam.features(), cam.depths(), u)
    sim, exact = cam.copy(), []
    for _ in range(pred.Np):
        sim.step(u, pred.Ts)
        exact.append(sim.features().reshape(-1))
    return float(np.abs(Y0 - np.array(exact)).max())


def test_prediction_is_first_order_accurate_and_depth_propagation_helps() -> None:
    rng = np.random.default_rng(11)
    const = HorizonPredictor(K, 0.04, 10)
    prop = HorizonPredictor(K, 0.04, 10, propagate_depth=True)
    e_const, e_prop, r_const, r_prop = [], [], [], []
    for _ in range(40):
        cam = _camera(rng)
        u = rng.uniform(-0.3, 0.3, 6)
        u[2] = rng.choice([-1, 1]) * rng.uniform(0.1, 0.3)  # always some approach or retreat
        e_const.append(_horizon_error(cam, u, const))
        e_prop.append(_horizon_error(cam, u, prop))
        r_const.append(e_const[-1] / _horizon_error(cam, 0.5 * u, const))
        r_prop.append(e_prop[-1] / _horizon_error(cam, 0.5 * u, prop))
    assert np.mean(e_prop) < 0.6 * np.mean(e_const)
    assert np.median(e_prop) < 5.0
    # The linearized pixel dynamics match the exact ones to second order in the motion;
    # holding the depth drops a second-order term. So halving the twist divides the
    # error by about 4 with constant depth and by about 8 with propagated depth.
    assert 3.0 < np.median(r_const) < 5.5
    assert 6.0 < np.median(r_prop) < 11.0
