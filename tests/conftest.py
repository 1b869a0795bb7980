"""Shared test setup and fixtures.

Importing ibvs_sim first selects the headless GL backend (EGL). The rendered scenes of the
vision tests: a free camera looking at the tag (``scene``), and the same with an occluder
that can be moved in front of it (``occluder_scene``); each is built once per test module
as ``(model, data, renderer)`` and its GL context freed after it.
"""

import ibvs_sim  # noqa: F401

# isort: split
from collections.abc import Callable, Iterator
from typing import Any

import mujoco
import pytest

#: ``(model, data, renderer)`` of a rendered test scene.
Scene = tuple[mujoco.MjModel, mujoco.MjData, Any]


def _rendered(build: Callable[[], mujoco.MjModel]) -> Iterator[Scene]:
    from ibvs_sim.sim.freecam_scene import CAMERA
    from ibvs_sim.sim.render import RgbdRenderer

    model = build()
    renderer = RgbdRenderer(model, CAMERA)
    try:
        yield model, mujoco.MjData(model), renderer
    finally:
        renderer.close()


@pytest.fixture(scope="module")
def scene() -> Iterator[Scene]:
    """The free camera and the tag (:func:`ibvs_sim.sim.freecam_scene.build_freecam_model`)."""
    from ibvs_sim.sim.freecam_scene import build_freecam_model

    yield from _rendered(build_freecam_model)


@pytest.fixture(scope="module")
def occluder_scene() -> Iterator[Scene]:
    """The free camera, the tag and a movable occluder (``vision_scenes.build_occluder_model``)."""
    from vision_scenes import build_occluder_model

    yield from _rendered(build_occluder_model)
