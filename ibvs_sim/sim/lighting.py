"""Soft, shadow-free lighting that keeps the tag's white below saturation."""

from __future__ import annotations

import mujoco

from ibvs_sim.core.camera import Intrinsics


def add_soft_lighting(spec: mujoco.MjSpec, intrinsics: Intrinsics) -> None:
    """Set visual options for exact depth and unsaturated whites on ``spec``.

    * ``offsamples = 0``: no multisampling, so the depth buffer holds exact surface depth.
    * An ambient-heavy headlight plus one soft overhead light: a white, matte surface
      renders at about 80-90 % of full scale at any tilt, never clipped.
    * The offscreen buffer is at least the camera resolution.
    """
    spec.visual.quality.offsamples = 0
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, intrinsics.width)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, intrinsics.height)
    spec.visual.headlight.ambient = [0.45, 0.45, 0.45]
    spec.visual.headlight.diffuse = [0.30, 0.30, 0.30]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    spec.worldbody.add_light(
        name="overhead",
        pos=[0.0, 0.0, 2.0],
        dir=[0.0, 0.0, -1.0],
        diffuse=[0.15, 0.15, 0.15],
        specular=[0.0, 0.0, 0.0],
        castshadow=False,
    )
