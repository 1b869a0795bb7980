"""What the camera is (``[camera]``) and what the controller believes of it (``[calibration]``).

:class:`CameraConfig` is the true camera: its lens (OpenCV's Brown-Conrady distortion
``[k1, k2, p1, p2, k3]``), exposure time, rolling-shutter readout, frame rate, image noise
and depth model. The intrinsics (focal lengths, principal point, image size) are the
scenario's, the paper's Table 2 unless a scenario changes them.
:class:`CalibrationConfig` is what the detector, the controller and the IK are told: the
believed intrinsics, lens and camera mount; the measured motion and every bound check use
the true camera.

The default profile ``"ideal"`` is an ideal pinhole with an instantaneous global shutter
that takes one noiseless frame per control period, with an exact depth image: the camera
every result before these settings had. ``"realsense"`` takes every value but the
intrinsics from public figures of Intel RealSense D4xx cameras (:data:`PROFILES`); any key
set beside it overrides that value.

Times in s, pixels in px, lengths in m, angles in deg.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.camera import Intrinsics
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.frames import so3_exp

#: Names of ``[camera] profile``.
PROFILE_NAMES = ("ideal", "realsense")
#: Depth models of ``[camera.depth] model``.
DEPTH_MODELS = ("exact", "stereo")
#: Largest magnitude of a radial coefficient k1, k2, k3 (a lens beyond it folds the image).
MAX_RADIAL = 1.0
#: Largest magnitude of a tangential coefficient p1, p2.
MAX_TANGENTIAL = 0.1


def check_distortion(key: str, coeffs: tuple[float, ...]) -> None:
    """Refuse coefficients that are not finite or fold the image.

    Raises:
        ConfigError: Naming ``key`` and the coefficient.
    """
    names = ("k1", "k2", "p1", "p2", "k3")
    if len(coeffs) != 5:
        raise ConfigError(f"{key} = {list(coeffs)!r} is invalid: expected [k1, k2, p1, p2, k3]")
    for name, c in zip(names, coeffs, strict=True):
        cap = MAX_TANGENTIAL if name.startswith("p") else MAX_RADIAL
        if not (math.isfinite(c) and abs(c) <= cap):
            raise ConfigError(f"{key} {name} = {c!r} is invalid: |{name}| must be at most {cap:g}")


def _positive(key: str, v: float) -> None:
    if not (math.isfinite(v) and v > 0.0):
        raise ConfigError(f"{key} = {v!r} is invalid: must be > 0")


def _at_least(key: str, v: float, lo: float) -> None:
    if not (math.isfinite(v) and v >= lo):
        raise ConfigError(f"{key} = {v!r} is invalid: must be >= {lo:g}")


@dataclass(frozen=True)
class DepthConfig:
    """The depth image (``[camera.depth]``).

    Attributes:
        model: "exact" (the rendered z-buffer) or "stereo" (per-pixel noise of an
            active stereo pair, invalid pixels where it cannot match).
        baseline_m: Stereo baseline B (m).
        subpixel_px: Disparity matching error (px RMS); the depth error's std at depth Z
            is ``Z**2 * subpixel_px / (fx * baseline_m)``.
        min_m: Nearest valid depth (m); nearer pixels read 0 (stereo only).
        max_m: Farthest valid depth (m); farther pixels read 0 (stereo only).
    """

    model: str = "exact"
    baseline_m: float = 0.050
    subpixel_px: float = 0.08
    min_m: float = 0.14
    max_m: float = 10.0

    def __post_init__(self) -> None:
        if self.model not in DEPTH_MODELS:
            raise ConfigError(
                f"camera.depth.model = {self.model!r} is invalid: allowed: "
                f"{', '.join(DEPTH_MODELS)}"
            )
        _positive("camera.depth.baseline_m", self.baseline_m)
        _at_least("camera.depth.subpixel_px", self.subpixel_px, 0.0)
        _at_least("camera.depth.min_m", self.min_m, 0.0)
        if not self.max_m > self.min_m:
            raise ConfigError(
                f"camera.depth.max_m = {self.max_m!r} is invalid: must be > camera.depth.min_m "
                f"({self.min_m})"
            )

    def depth_std_m(self, Z: float | NDArray[np.float64], fx: float) -> Any:
        """Standard deviation (m) of the stereo depth at depth ``Z`` (m) for focal ``fx`` (px)."""
        return np.asarray(Z, dtype=float) ** 2 * self.subpixel_px / (fx * self.baseline_m)


@dataclass(frozen=True)
class CameraConfig:
    """The true camera (``[camera]``).

    Attributes:
        profile: "ideal" or "realsense"; the defaults of every other key (:data:`PROFILES`).
        distortion: The lens, OpenCV's ``[k1, k2, p1, p2, k3]``; the image is rendered wider
            and remapped, so the 640x480 frame is the lens's, with no black border.
        exposure_s: Exposure time (s); the image integrates the scene over it (motion blur).
        readout_s: Rolling-shutter readout (s): row r starts its exposure
            ``r / height * readout_s`` after row 0. 0: a global shutter.
        frame_rate_hz: Frames per second, independent of the control period; None (the key
            absent): one frame at every control step. The controller uses the newest
            complete frame; the sensor's latency adds to its age.
        subframes: Renders per frame that integrate the exposure and the readout (used
            when either is > 0); the cost of a frame grows with it.
        full_well_e: Electrons of a white pixel at illumination 1 (shot noise, Poisson);
            0: no shot noise.
        read_noise_e: Read noise (electrons RMS); 0: none.
        illumination: Scale of the scene's light on the sensor (1: the rendered image); a
            dimmer scene collects fewer electrons and is noisier. The image is quantized to
            8 bits after the noise.
        depth: The depth image (``[camera.depth]``).
    """

    profile: str = "ideal"
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    exposure_s: float = 0.0
    readout_s: float = 0.0
    frame_rate_hz: float | None = None
    subframes: int = 8
    full_well_e: float = 0.0
    read_noise_e: float = 0.0
    illumination: float = 1.0
    depth: DepthConfig = field(default_factory=DepthConfig)

    def __post_init__(self) -> None:
        if self.profile not in PROFILE_NAMES:
            raise ConfigError(
                f"camera.profile = {self.profile!r} is invalid: allowed: {', '.join(PROFILE_NAMES)}"
            )
        if len(self.distortion) != 5:
            raise ConfigError(
                f"camera.distortion = {list(self.distortion)!r} is invalid: expected "
                "[k1, k2, p1, p2, k3]"
            )
        check_distortion("camera.distortion", self.distortion)
        _at_least("camera.exposure_s", self.exposure_s, 0.0)
        _at_least("camera.readout_s", self.readout_s, 0.0)
        if self.frame_rate_hz is not None:
            _positive("camera.frame_rate_hz", self.frame_rate_hz)
        if isinstance(self.subframes, bool) or not isinstance(self.subframes, int):
            raise ConfigError(f"camera.subframes = {self.subframes!r} is invalid: an integer")
        if not 1 <= self.subframes <= 64:
            raise ConfigError(f"camera.subframes = {self.subframes!r} is invalid: 1 to 64")
        _at_least("camera.full_well_e", self.full_well_e, 0.0)
        _at_least("camera.read_noise_e", self.read_noise_e, 0.0)
        _positive("camera.illumination", self.illumination)

    @property
    def is_ideal(self) -> bool:
        """Whether this is the ideal camera (every trajectory as without these settings)."""
        return self == CameraConfig()

    @property
    def has_distortion(self) -> bool:
        """Whether the lens distorts."""
        return any(c != 0.0 for c in self.distortion)

    @property
    def has_image_noise(self) -> bool:
        """Whether the image gets shot or read noise."""
        return self.full_well_e > 0.0 or self.read_noise_e > 0.0

    @property
    def integrates_time(self) -> bool:
        """Whether a frame spans time (exposure or rolling-shutter readout)."""
        return self.exposure_s > 0.0 or self.readout_s > 0.0

    def frame_period_s(self, control_period_s: float) -> float:
        """Seconds between frames (the control period when the frame rate is not set)."""
        return control_period_s if self.frame_rate_hz is None else 1.0 / self.frame_rate_hz

    def check_timing(self, control_period_s: float) -> None:
        """Refuse an exposure or a readout that does not fit in the frame period.

        Raises:
            ConfigError: Naming the key.
        """
        period = self.frame_period_s(control_period_s)
        which = "1 / camera.frame_rate_hz" if self.frame_rate_hz else "the control period"
        for key, value in (
            ("camera.readout_s", self.readout_s),
            ("camera.exposure_s", self.exposure_s),
        ):
            if value > period:
                raise ConfigError(
                    f"{key} = {value!r} is invalid: longer than the frame period "
                    f"({period:.4g} s, {which})"
                )


#: Intel RealSense D4xx figures (the colour stream at 640x480, 30 fps) that the
#: ``"realsense"`` profile takes; the intrinsics stay the paper's. Sources are named in the
#: docs (docs/camera.md).
REALSENSE = CameraConfig(
    profile="realsense",
    distortion=(-0.055, 0.066, 0.0002, 0.0008, -0.021),
    exposure_s=0.008,
    readout_s=0.015,
    frame_rate_hz=30.0,
    subframes=8,
    full_well_e=4500.0,
    read_noise_e=2.5,
    illumination=1.0,
    depth=DepthConfig(model="stereo", baseline_m=0.050, subpixel_px=0.08, min_m=0.14, max_m=10.0),
)

#: The camera profiles: the defaults of every ``[camera]`` key.
PROFILES: dict[str, CameraConfig] = {"ideal": CameraConfig(), "realsense": REALSENSE}


@dataclass(frozen=True)
class CalibrationConfig:
    """What the detector, the controller and the IK believe of the camera (``[calibration]``).

    Attributes:
        intrinsics_scale: Believed ``fx, fy`` over the true ones.
        principal_offset_px: Believed principal point minus the true one ``(du, dv)`` (px).
        distortion: The believed lens ``[k1, k2, p1, p2, k3]``; None (the key absent): the
            true one. The detector undistorts the corners with it.
        hand_eye_xyz_m: Believed camera mount minus the true one, translation in the
            flange frame (m).
        hand_eye_rpy_deg: Believed mount's rotation error, roll-pitch-yaw about the camera's
            own axes (deg, OpenCV camera frame).
    """

    intrinsics_scale: tuple[float, float] = (1.0, 1.0)
    principal_offset_px: tuple[float, float] = (0.0, 0.0)
    distortion: tuple[float, float, float, float, float] | None = None
    hand_eye_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hand_eye_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for i, s in enumerate(self.intrinsics_scale):
            if not (math.isfinite(s) and s > 0.0):
                raise ConfigError(
                    f"calibration.intrinsics_scale[{i}] = {s!r} is invalid: must be > 0"
                )
        if self.distortion is not None:
            check_distortion("calibration.distortion", self.distortion)

    @property
    def is_exact(self) -> bool:
        """Whether the controller knows the camera exactly (with the true lens)."""
        return self == CalibrationConfig()

    def believed_intrinsics(self, true: Intrinsics) -> Intrinsics:
        """The intrinsics the detector and the controller use."""
        if self.intrinsics_scale == (1.0, 1.0) and self.principal_offset_px == (0.0, 0.0):
            return true
        sx, sy = self.intrinsics_scale
        du, dv = self.principal_offset_px
        return dataclasses.replace(
            true, fx=true.fx * sx, fy=true.fy * sy, cx=true.cx + du, cy=true.cy + dv
        )

    def believed_distortion(self, true: CameraConfig) -> tuple[float, ...]:
        """The lens the detector undistorts with."""
        return true.distortion if self.distortion is None else self.distortion

    @property
    def has_mount_error(self) -> bool:
        """Whether the believed camera mount differs from the true one."""
        return self.hand_eye_xyz_m != (0.0, 0.0, 0.0) or self.hand_eye_rpy_deg != (0.0, 0.0, 0.0)

    def mount_error(self, R_flange_cam: NDArray[np.float64]) -> NDArray[np.float64]:
        """The believed camera frame in the true one, ``T_cam_believed`` (4, 4).

        Args:
            R_flange_cam: Orientation (3, 3) of the true camera frame in the flange frame,
                in which :attr:`hand_eye_xyz_m` is given.
        """
        r, p, y = np.radians(self.hand_eye_rpy_deg)
        T = np.eye(4)
        # roll, pitch, yaw about the fixed camera axes x, y, z: Rz(yaw) Ry(pitch) Rx(roll)
        T[:3, :3] = so3_exp([0.0, 0.0, y]) @ so3_exp([0.0, p, 0.0]) @ so3_exp([r, 0.0, 0.0])
        T[:3, 3] = np.asarray(R_flange_cam, dtype=float).T @ np.asarray(self.hand_eye_xyz_m)
        return T


__all__ = [
    "DEPTH_MODELS",
    "PROFILES",
    "PROFILE_NAMES",
    "REALSENSE",
    "CalibrationConfig",
    "CameraConfig",
    "DepthConfig",
    "check_distortion",
]
