"""A camera that is not ideal: one module per effect of frame formation.

:mod:`ibvs_sim.core.lens` (distortion and the remap of a wider render), :mod:`.exposure`
(exposure and rolling shutter over subframe renders), :mod:`.image_noise` (shot and read
noise, quantization), :mod:`.stereo` (stereo depth), and :mod:`.formation` that applies them in
turn to renders of a scene over time (:class:`~.formation.FrameFormer`).
"""

from ibvs_sim.core.lens import Lens
from ibvs_sim.sensor.camera.formation import FormedFrame, FrameFormer, SceneAt

__all__ = ["FormedFrame", "FrameFormer", "Lens", "SceneAt"]
