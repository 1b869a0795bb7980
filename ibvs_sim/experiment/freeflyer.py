"""A free-flying pinhole camera looking at static points: the controllers' first plant.

:class:`FreeFlyingCamera` is a :class:`~ibvs_sim.plant.plant.Plant` without an arm (its
``arm_state`` is None). The camera has no dynamics: the commanded twist ``[v; w]`` (OpenCV
camera frame, m/s and rad/s) is held over each period and integrated exactly on SE(3),
``T_world_cam <- T_world_cam @ se3_exp(twist * dt)``. Features are exact pinhole
projections of the points (px), depths their planar Z in the camera frame (m).

The paper's set-point tests (Table 3) are rebuilt with a square tag of side ``side_m``
in the world frame (the tag frame of :mod:`ibvs_sim.core.tag_geometry`): the initial camera
pose is the PnP pose of the tag's corners seen at the table's pixels; the desired
features are the 120 px square centred on the principal point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ibvs_sim.control.base import Controller
from ibvs_sim.control.output import ControlOutput
from ibvs_sim.control.protocol import compensates_latency
from ibvs_sim.core.camera import PAPER_INTRINSICS, Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import inv_T, make_T, se3_exp, transform_points
from ibvs_sim.core.pose import pose_from_features
from ibvs_sim.core.tag_geometry import R_TAG_CV_UPRIGHT, corners_in_tag
from ibvs_sim.plant.plant import Actuation

#: Table 3, initial features p1..p4 (px) of Test 1 and Test 2.
TEST_INITIAL_FEATURES: dict[str, NDArray[np.float64]] = {
    "test1": np.array([[210.0, 370.0], [194.0, 292.0], [141.0, 313.0], [152.0, 387.0]]),
    "test2": np.array([[316.0, 338.0], [303.0, 220.0], [185.0, 236.0], [198.0, 352.0]]),
}
#: Table 3, desired features p1..p4 (px) of both tests.
DESIRED_FEATURES: NDArray[np.float64] = np.array(
    [[380.0, 300.0], [380.0, 180.0], [260.0, 180.0], [260.0, 300.0]]
)


class FreeFlyingCamera:
    """A camera integrating body twists exactly, observing fixed world points.

    Args:
        points_world: Points (N, 3) in the world frame, m.
        T_world_cam: Initial camera pose (4, 4), OpenCV camera frame in the world.
        intrinsics: Camera intrinsics.
    """

    def __init__(
        self,
        points_world: ArrayLike,
        T_world_cam: ArrayLike,
        intrinsics: Intrinsics = PAPER_INTRINSICS,
    ) -> None:
        P = np.asarray(points_world, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3:
            raise ConfigError(f"points_world must have shape (N, 3), got {P.shape}")
        T = np.asarray(T_world_cam, dtype=float)
        if T.shape != (4, 4):
            raise ConfigError(f"T_world_cam must be 4x4, got {T.shape}")
        self.points_world = P.copy()
        self.T_world_cam = T.copy()
        self.intrinsics = intrinsics

    def points_cam(self) -> NDArray[np.float64]:
        """Points (N, 3) in the camera frame, m."""
        return transform_points(inv_T(self.T_world_cam), self.points_world)

    def features(self) -> NDArray[np.float64]:
        """Exact projections (N, 2), px."""
        return self.intrinsics.project(self.points_cam())

    def depths(self) -> NDArray[np.float64]:
        """Planar depths Z (N,), m."""
        return self.points_cam()[:, 2]

    def step(self, twist: ArrayLike, dt: float) -> None:
        """Move under the body twist (6,) held for ``dt`` seconds."""
        xi = np.asarray(twist, dtype=float).reshape(6)
        self.T_world_cam = self.T_world_cam @ se3_exp(xi * float(dt))

    # ------------------------------------------------------------------ the plant interface

    def camera_pose(self) -> NDArray[np.float64]:
        """``T_world_cam`` (4, 4) now (a copy)."""
        return self.T_world_cam.copy()

    def arm_state(self) -> None:
        """None: no arm carries the camera, so no joint limits apply."""
        return None

    def act(self, twist_cv: ArrayLike, dt: float) -> Actuation:
        """:meth:`step`; the twist is realized exactly (no joints, no limits)."""
        xi = np.asarray(twist_cv, dtype=float).reshape(6).copy()
        self.step(xi, dt)
        return Actuation(qdot=np.zeros(0), twist_measured=xi, twist_realized=xi)

    def copy(self) -> FreeFlyingCamera:
        """An independent camera in the same state."""
        return FreeFlyingCamera(self.points_world, self.T_world_cam, self.intrinsics)


def desired_depth(
    side_m: float, intrinsics: Intrinsics = PAPER_INTRINSICS, span_px: float = 120.0
) -> float:
    """Depth (m) at which a fronto-parallel tag of side ``side_m`` spans ``span_px`` pixels."""
    return intrinsics.fx * float(side_m) / float(span_px)


def desired_pose(side_m: float, intrinsics: Intrinsics = PAPER_INTRINSICS) -> NDArray[np.float64]:
    """``T_tag_cam`` (4, 4) whose view of the tag is Table 3's desired 120 px square."""
    return make_T(R_TAG_CV_UPRIGHT, [0.0, 0.0, desired_depth(side_m, intrinsics)])


def paper_scenario(
    name: str, side_m: float = 0.10, intrinsics: Intrinsics = PAPER_INTRINSICS
) -> FreeFlyingCamera:
    """A free-flying camera at the initial pose of Table 3's ``"test1"`` or ``"test2"``.

    The world frame is the tag frame; the points are the tag corners p1..p4.
    """
    key = str(name).lower()
    if key not in TEST_INITIAL_FEATURES:
        raise ConfigError(f"unknown test {name!r}; valid: {', '.join(TEST_INITIAL_FEATURES)}")
    corners = corners_in_tag(side_m)
    T_cam_tag = pose_from_features(TEST_INITIAL_FEATURES[key], corners, intrinsics)
    return FreeFlyingCamera(corners, inv_T(T_cam_tag), intrinsics)


@dataclass
class FreeFlyerRun:
    """Samples of a closed-loop run at the control rate.

    Attributes:
        t: Sample times (K+1,), s.
        features: True features (K+1, N, 2), px (the controller may have seen noisy ones).
        depths: True depths (K+1, N), m.
        twists: Commands (K, 6) applied over each period.
        outputs: The controller's diagnostics, one per step (K).
    """

    t: NDArray[np.float64]
    features: NDArray[np.float64]
    depths: NDArray[np.float64]
    twists: NDArray[np.float64]
    outputs: list[ControlOutput] = field(default_factory=list)


def simulate(
    controller: Controller,
    camera: FreeFlyingCamera,
    desired: ArrayLike,
    duration_s: float,
    *,
    noise_px: float = 0.0,
    rng: np.random.Generator | None = None,
    latency_steps: int = 0,
) -> FreeFlyerRun:
    """Close the loop between a controller and a free-flying camera.

    The controller is reset first; the camera is moved in place. At each period the
    controller sees the features (plus Gaussian noise of ``noise_px`` standard deviation
    when > 0, drawn from ``rng``) and the true depths taken ``latency_steps`` periods
    earlier (the first ones during the first steps, as in the simulated loop; a
    controller with ``compensates_latency`` is told the latency); its twist is then held
    for Ts.
    """
    Ts = controller.config.Ts
    n = round(float(duration_s) / Ts)
    if n < 1:
        raise ConfigError(f"duration_s={duration_s!r} must cover at least one period ({Ts} s)")
    if noise_px > 0 and rng is None:
        raise ConfigError("noise_px > 0 needs an rng (numpy.random.Generator)")
    if isinstance(latency_steps, bool) or int(latency_steps) != latency_steps or latency_steps < 0:
        raise ConfigError(f"latency_steps={latency_steps!r} must be an integer >= 0")
    if compensates_latency(controller):
        controller.set_latency(int(latency_steps))
    controller.reset()
    feats = [camera.features()]
    deps = [camera.depths()]
    twists = []
    outs = []
    for k in range(n):
        seen = max(0, k - int(latency_steps))
        f = feats[seen]
        if noise_px > 0:
            f = f + rng.normal(0.0, noise_px, f.shape)  # type: ignore[union-attr]
        out = controller.step(f, deps[seen], desired)
        camera.act(out.twist, Ts)
        twists.append(out.twist)
        outs.append(out)
        feats.append(camera.features())
        deps.append(camera.depths())
    return FreeFlyerRun(
        t=Ts * np.arange(n + 1),
        features=np.array(feats),
        depths=np.array(deps),
        twists=np.array(twists),
        outputs=outs,
    )
