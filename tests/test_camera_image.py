"""A camera that is not ideal, checked against physics: motion blur, rolling shutter, lens
distortion, stereo depth noise, image noise (free-flying camera over the tag)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from vision_scenes import R_UPRIGHT, SIDE, project_corners, view_pose

from ibvs_sim.core.frames import make_T, se3_exp
from ibvs_sim.sensor.camera import FrameFormer
from ibvs_sim.sensor.camera.image_noise import predicted_variance
from ibvs_sim.sensor.camera.moving import moving_scene
from ibvs_sim.sensor.camera_config import CameraConfig, DepthConfig
from ibvs_sim.sim.freecam_scene import CAMERA, build_freecam_model, set_camera_pose
from ibvs_sim.vision.detector import DetectorOptions, TagDetector

Z = 0.3  # camera height above the tag (m)


@pytest.fixture(scope="module")
def scene() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = build_freecam_model()
    return model, mujoco.MjData(model)


def _place(model: mujoco.MjModel):
    return lambda data, T: set_camera_pose(model, data, T)


def _gray(rgb: np.ndarray) -> np.ndarray:
    return rgb.astype(np.float64).mean(axis=2)


def _still(model, data, T):
    set_camera_pose(model, data, T)
    return lambda _t: data


def _edge_u(gray: np.ndarray, row: int, u0: int, u1: int) -> float:
    """Sub-pixel position of a white-to-black edge in ``gray[row, u0:u1]``: the left end's
    pixel edge plus the white length (pixel values proportional to the white area)."""
    p = gray[row, u0:u1]
    white, black = p[:3].mean(), p[-3:].mean()
    return u0 - 0.5 + float(((p - black) / (white - black)).sum())


def _spread_px2(gray: np.ndarray, rows: slice, u0: int, u1: int) -> float:
    """Variance (px^2) of the edge's derivative profile across ``u0:u1`` (mean of ``rows``)."""
    p = gray[rows, u0:u1].mean(axis=0)
    g = -np.diff(p)
    u = np.arange(g.size) + 0.5
    w = g / g.sum()
    mean = (w * u).sum()
    return float((w * (u - mean) ** 2).sum())


def test_motion_blur_smears_an_edge_over_f_v_t_over_z(scene) -> None:
    model, data = scene
    fx = 383.57
    v, t_exp = 0.25, 0.02
    L = fx * v * t_exp / Z  # 6.4 px
    T_mid = make_T(R_UPRIGHT, [0.0, 0.0, Z])
    twist = np.array([v, 0.0, 0.0, 0.0, 0.0, 0.0])
    T0 = T_mid @ se3_exp(-0.5 * t_exp * twist)
    blur = FrameFormer(model, CAMERA, CameraConfig(exposure_s=t_exp, subframes=32))
    moving = blur.form(moving_scene(data, _place(model), T0, twist), 0.0).rgb
    still = blur.form(_still(model, data, T_mid), 0.0, renders=1).rgb
    # The black square's left edge, near u = 320 - fx * SIDE / 2 / Z (white margin left).
    edge = round(320 - fx * 0.5 * SIDE / Z)
    rows = slice(232, 249)
    grow = _spread_px2(_gray(moving), rows, edge - 8, edge + 9) - _spread_px2(
        _gray(still), rows, edge - 8, edge + 9
    )
    # A box blur of L px adds L^2 / 12 to the variance of the edge's spread.
    assert np.sqrt(12.0 * grow) == pytest.approx(L, rel=0.10)


def test_rolling_shutter_slants_a_vertical_edge_by_f_v_readout(scene) -> None:
    model, data = scene
    fx, H = 383.57, 480
    v, readout = 0.5, 0.03
    T_mid = make_T(R_UPRIGHT, [0.0, 0.0, Z])  # the pose when the middle row is exposed
    twist = np.array([v, 0.0, 0.0, 0.0, 0.0, 0.0])
    T0 = T_mid @ se3_exp(-0.5 * readout * twist)
    rs = FrameFormer(model, CAMERA, CameraConfig(readout_s=readout, subframes=32))
    moving = _gray(rs.form(moving_scene(data, _place(model), T0, twist), 0.0).rgb)
    still = _gray(rs.form(_still(model, data, T_mid), 0.0, renders=1).rgb)
    top, bottom = 185, 295  # rows across the black square's left edge
    edge = round(320 - fx * 0.5 * SIDE / Z)
    window = (edge - 9, edge + 10)

    def slant(img: np.ndarray) -> float:
        return _edge_u(img, bottom, *window) - _edge_u(img, top, *window)

    # The camera moves +x, so the scene moves -u by fx v / Z px/s; later rows see it later.
    expected = -fx * v * readout * (bottom - top) / H / Z
    assert slant(moving) - slant(still) == pytest.approx(expected, rel=0.10)


def _views_in_distorted_image(rng, n, former, margin_px=12.0):
    """Seeded views whose tag corners lie inside the lens's image, spread over it."""
    K = former.intrinsics
    out = []
    while len(out) < n:
        T = view_pose(
            dist=rng.uniform(0.25, 0.45),
            tilt_deg=rng.uniform(0.0, 35.0),
            tilt_azimuth_deg=rng.uniform(0.0, 360.0),
            roll_deg=rng.uniform(0.0, 360.0),
            look_at=tuple(rng.uniform(-0.09, 0.09, size=2)),
        )
        px, _ = project_corners(T, K)
        if K.in_image(former.lens.distort(px), margin=margin_px).all():
            out.append(T)
    return out


def test_corners_undistorted_with_the_true_lens_match_the_exact_projection(scene) -> None:
    model, data = scene
    rng = np.random.default_rng(26)
    detector = TagDetector(DetectorOptions(tag_side_m=SIDE))
    lenses = [
        (-0.2, 0.05, 0.001, -0.001, 0.0),
        (0.2, -0.05, -0.001, 0.001, 0.0),
        (-0.12, 0.0, 0.0, 0.0, 0.01),
        (0.1, 0.02, 0.0005, 0.0, 0.0),
    ]
    errors, far = [], []
    for coeffs in lenses:
        former = FrameFormer(model, CAMERA, CameraConfig(distortion=coeffs))
        for T in _views_in_distorted_image(rng, 10, former):
            frame = former.form(_still(model, data, T), 0.0)
            det = detector.detect(frame.rgb, frame.depth, former.intrinsics, lens=former.lens)
            assert det.status == "ok", det.detail
            px, _ = project_corners(T, former.intrinsics)
            errors.append(np.linalg.norm(det.corners_px - px, axis=1))
            far.append(np.linalg.norm(former.lens.distort(px) - px, axis=1))
        former.close()
    errors = np.concatenate(errors)
    assert len(errors) >= 4 * 40
    assert np.concatenate(far).max() > 10.0  # the lens moves some corners by > 10 px
    assert errors.mean() < 0.15


@pytest.mark.parametrize("depth_m", [0.3, 0.5, 0.8])
def test_stereo_depth_noise_follows_z2_subpixel_over_f_b(scene, depth_m: float) -> None:
    model, data = scene
    cfg = DepthConfig(model="stereo", baseline_m=0.05, subpixel_px=0.5, min_m=0.1, max_m=5.0)
    former = FrameFormer(model, CAMERA, CameraConfig(depth=cfg))
    T = make_T(R_UPRIGHT, [0.0, 0.0, depth_m])
    depth = former.form(_still(model, data, T), 0.0, np.random.default_rng(3)).depth
    half = int(0.3 * 383.57 * SIDE / depth_m)  # well inside the tag's face
    patch = depth[240 - half : 240 + half, 320 - half : 320 + half].astype(np.float64)
    assert (patch > 0).all()
    v, u = np.mgrid[: patch.shape[0], : patch.shape[1]]
    A = np.column_stack([u.ravel(), v.ravel(), np.ones(u.size)])
    resid = patch.ravel() - A @ np.linalg.lstsq(A, patch.ravel(), rcond=None)[0]
    expected = depth_m**2 * 0.5 / (383.57 * 0.05)  # Intel's stereo RMS error formula
    assert resid.std() == pytest.approx(expected, rel=0.10)
    former.close()


def test_stereo_depth_is_invalid_out_of_range_and_at_the_tag_outline(scene) -> None:
    model, data = scene
    T = make_T(R_UPRIGHT, [0.0, 0.0, Z])
    near = DepthConfig(model="stereo", min_m=Z + 0.01)
    too_near = FrameFormer(model, CAMERA, CameraConfig(depth=near))
    d_near = too_near.form(_still(model, data, T), 0.0, np.random.default_rng(0)).depth
    assert (d_near[200:280, 280:360] == 0).all()  # the tag, nearer than min_m
    assert (d_near[10:30, 10:30] > 0).all()  # the floor, 5 cm lower
    ok = FrameFormer(model, CAMERA, CameraConfig(depth=DepthConfig(model="stereo")))
    depth = ok.form(_still(model, data, T), 0.0, np.random.default_rng(0)).depth
    # The tag's face (10/8 of the side) ends at u = 320 - fx * 0.625 SIDE / Z: its edge
    # stands above the floor, a depth discontinuity.
    rim = 320 - 383.57 * 0.625 * SIDE / Z
    assert (depth[235:245, int(np.floor(rim)) : int(np.ceil(rim)) + 1] == 0).all()
    assert (depth[235:245, int(rim) + 4 : int(rim) + 20] > 0).all()
    too_near.close()
    ok.close()


def test_image_noise_variance_is_shot_plus_read_plus_quantization(scene) -> None:
    model, data = scene
    T = make_T(R_UPRIGHT, [0.0, 0.0, Z])
    clean = FrameFormer(model, CAMERA, CameraConfig())
    level = clean.form(_still(model, data, T), 0.0).rgb[20:120, 20:120].astype(np.float64)
    assert level.std(axis=(0, 1)).max() < 0.6  # a flat patch of the floor
    variances = []
    for illumination in (1.0, 0.25):
        cam = CameraConfig(full_well_e=2000.0, read_noise_e=6.0, illumination=illumination)
        noisy = FrameFormer(model, CAMERA, cam, renderer=clean.renderer)
        rgb = noisy.form(_still(model, data, T), 0.0, np.random.default_rng(1)).rgb
        patch = rgb[20:120, 20:120].astype(np.float64) - level
        for c in range(3):
            # Poisson shot noise of S = illumination * full_well * I / 255 electrons, read
            # noise, through the gain that maps the white level to 255, and 1/12 of
            # quantization.
            S = illumination * 2000.0 * level[..., c].mean() / 255.0
            g = 255.0 / (illumination * 2000.0)
            expected = g * g * (S + 36.0) + 1.0 / 12.0
            assert expected == pytest.approx(predicted_variance(cam, level[..., c].mean()))
            assert patch[..., c].var() == pytest.approx(expected, rel=0.10)
        variances.append(patch.var())
    assert variances[1] > 3.0 * variances[0]  # a quarter of the light: about 4x the variance
    clean.close()


def test_a_camera_without_noise_draws_nothing(scene) -> None:
    model, data = scene
    T = view_pose(0.35, tilt_deg=10.0)
    rng = np.random.default_rng(7)
    state = rng.bit_generator.state
    former = FrameFormer(model, CAMERA, CameraConfig(distortion=(-0.1, 0, 0, 0, 0), readout_s=0.01))
    former.form(_still(model, data, T), 0.0, rng)
    assert rng.bit_generator.state == state
    former.close()
