"""Perception: AprilTag corner features and their depths from RGB-D images.

Public API:
    * :func:`detect_tag`, :class:`TagDetector`, :class:`DetectorOptions`: detection.
    * :data:`BACKENDS`: the tag decoders ("opencv", "apriltag3").
    * :class:`TagTracker`: detection in a window around the predicted corners.
    * :class:`TagDetection`, :data:`STATUSES`: the result value (corners p1..p4 = the
      upright canonical marker's bottom-right, top-right, top-left, bottom-left corner).
    * :class:`DepthOptions`: the corner-depth plane fit.
    * :class:`NoiseConfig`, :func:`apply_noise`, :func:`add_depth_image_noise`: sensor noise.

The layer needs no simulator: the feature sources that turn simulator state into features
are in :mod:`ibvs_sim.sensor`.
"""

from __future__ import annotations

from ibvs_sim.vision.backends import BACKENDS
from ibvs_sim.vision.depth import DepthOptions
from ibvs_sim.vision.detector import DetectorOptions, TagDetector, detect_tag
from ibvs_sim.vision.noise import NoiseConfig, add_depth_image_noise, apply_noise
from ibvs_sim.vision.result import FEATURE_NAMES, STATUSES, Status, TagDetection
from ibvs_sim.vision.tracking import TagTracker

__all__ = [
    "BACKENDS",
    "FEATURE_NAMES",
    "STATUSES",
    "DepthOptions",
    "DetectorOptions",
    "NoiseConfig",
    "Status",
    "TagDetection",
    "TagDetector",
    "TagTracker",
    "add_depth_image_noise",
    "apply_noise",
    "detect_tag",
]
