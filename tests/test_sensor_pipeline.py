"""The sensor pipeline's parts: latency buffer, drops and noise, wrapping stages.

Oracles: a hand-computed delivery sequence for the latency buffer; an independent
generator with the same seed, drawn in the documented order (one uniform for the drop,
then 8 pixel and 4 depth normals), for the corruption stage; call logs for the stages.
"""

from __future__ import annotations

import numpy as np
import pytest

from ibvs_sim.core.camera import PAPER_INTRINSICS
from ibvs_sim.core.errors import ConfigError
from ibvs_sim.sensor.corruption import SensorCorruption
from ibvs_sim.sensor.feature_source import FeatureSource
from ibvs_sim.sensor.latency_buffer import LatencyBuffer
from ibvs_sim.sensor.pipeline import SensorPipeline
from ibvs_sim.sensor.stage import WrappingStage
from ibvs_sim.vision import NoiseConfig, TagDetection

CORNERS = np.array([[300.0, 200.0], [340.0, 200.0], [340.0, 240.0], [300.0, 240.0]])
DEPTHS = np.array([0.30, 0.31, 0.32, 0.33])


def _det(i: int, status: str = "ok") -> TagDetection:
    if status != "ok":
        return TagDetection.empty(status, 0, f"frame {i}")  # type: ignore[arg-type]
    return TagDetection(status="ok", corners_px=CORNERS + i, depths=DEPTHS, corner_ok=[True] * 4)


class FakeSource:
    """A source that logs what it is asked and gives frame i's measurement at call i."""

    intrinsics = PAPER_INTRINSICS

    def __init__(self, statuses: list[str] | None = None, lost_draws_noise: bool = True):
        self.lost_draws_noise = lost_draws_noise
        self.statuses = statuses
        self.log: list[str] = []
        self.n = 0

    @property
    def last_frame(self) -> None:
        return None

    def reset(self) -> None:
        self.log.append("reset")

    def measure(self, data: object) -> TagDetection:
        self.log.append(f"measure {self.n}")
        status = self.statuses[self.n] if self.statuses else "ok"
        self.n += 1
        return _det(self.n - 1, status)

    def drop(self) -> TagDetection:
        self.log.append(f"drop {self.n}")
        self.n += 1
        return TagDetection.empty("dropped", 0, "frame dropped")


def test_the_fake_is_a_feature_source() -> None:
    assert isinstance(FakeSource(), FeatureSource)


def test_latency_buffer_delivers_the_measurement_taken_latency_steps_earlier() -> None:
    # latency 2: steps 0..5 use the measurements of steps 0, 0, 0, 1, 2, 3
    buf = LatencyBuffer(2)
    dets = [_det(i) for i in range(6)]
    got = []
    for k, d in enumerate(dets):
        buf.push(k, d)
        got.append(buf.deliver(k))
        assert len(buf) == min(k + 1, 3)
    assert [dets.index(g) for g in got] == [0, 0, 0, 1, 2, 3]
    # latency 0: each step its own
    buf0 = LatencyBuffer(0)
    for k, d in enumerate(dets[:3]):
        buf0.push(k, d)
        assert buf0.deliver(k) is d


def test_latency_buffer_serves_a_step_whose_own_frame_comes_later() -> None:
    """Rendering ahead pushes step k - 1's measurement at step k (step 0's at once): with
    latency 1, steps 0..4 still use the measurements of steps 0, 0, 1, 2, 3."""
    buf = LatencyBuffer(1)
    dets = [_det(i) for i in range(5)]
    buf.push(0, dets[0])
    got = [buf.deliver(0)]
    for k in range(1, 5):
        if k >= 2:
            buf.push(k - 1, dets[k - 1])
        got.append(buf.deliver(k))
    assert [dets.index(g) for g in got] == [0, 0, 1, 2, 3]


def test_latency_buffer_refuses_steps_out_of_order_and_gone_measurements() -> None:
    buf = LatencyBuffer(1)
    buf.push(0, _det(0))
    with pytest.raises(ConfigError, match="expected step 1"):
        buf.push(2, _det(2))
    buf.push(1, _det(1))
    buf.push(2, _det(2))
    with pytest.raises(ConfigError, match="step 0"):
        buf.deliver(0)  # latency 1 keeps steps 1 and 2 only
    buf.clear()
    assert len(buf) == 0
    buf.push(0, _det(5))  # a new episode starts at step 0 again
    with pytest.raises(ConfigError):
        LatencyBuffer(-1)


def test_drops_are_drawn_before_measuring_and_noise_after_in_the_documented_order() -> None:
    noise = NoiseConfig(pixel_sigma_px=0.7, depth_k_per_m=0.02, drop_prob=0.3)
    src = FakeSource()
    stage = SensorCorruption(src, noise)
    rng, ref = np.random.default_rng(7), np.random.default_rng(7)
    n_dropped = 0
    for i in range(60):
        det = stage.measure(None, rng)  # type: ignore[arg-type]
        if ref.random() < 0.3:
            n_dropped += 1
            assert det.status == "dropped" and src.log[-1] == f"drop {i}"
            continue
        assert src.log[-1] == f"measure {i}"  # measured only when not dropped
        px = CORNERS + i + ref.normal(0.0, 0.7, size=(4, 2))
        z = DEPTHS + 0.02 * DEPTHS**2 * ref.standard_normal(4)
        assert np.array_equal(det.corners_px, px) and np.array_equal(det.depths, z)
    assert 5 < n_dropped < 35
    assert rng.bit_generator.state == ref.bit_generator.state


def test_a_lost_tag_draws_noise_only_where_the_source_says_so() -> None:
    noise = NoiseConfig(pixel_sigma_px=1.0)
    statuses = ["ok", "not_found", "ok"]
    for lost_draws in (True, False):
        stage = SensorCorruption(FakeSource(statuses, lost_draws_noise=lost_draws), noise)
        rng, ref = np.random.default_rng(3), np.random.default_rng(3)
        out = [stage.measure(None, rng) for _ in statuses]  # type: ignore[arg-type]
        ref.normal(size=8)  # frame 0
        if lost_draws:
            ref.normal(size=8)  # frame 1: a detector that ran and found nothing
        assert np.array_equal(out[2].corners_px, CORNERS + 2 + ref.normal(0.0, 1.0, (4, 2)))
        assert out[1].status == "not_found" and np.isnan(out[1].corners_px).all()


def test_an_ideal_sensor_draws_nothing_and_a_noisy_one_needs_a_generator() -> None:
    ideal = SensorCorruption(FakeSource())
    assert ideal.measure(None, None).status == "ok"  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="Generator"):
        SensorCorruption(FakeSource(), NoiseConfig(drop_prob=0.1)).measure(None, None)  # type: ignore[arg-type]


class Logging(WrappingStage):
    def __init__(self, name: str, log: list[str]) -> None:
        super().__init__()
        self.name, self.log = name, log

    def measure(self, data, rng):  # type: ignore[no-untyped-def]
        self.log.append(f"{self.name} before")
        det = self._inner.measure(data, rng)
        self.log.append(f"{self.name} after {det.status}")
        return det.replace(detail=det.detail + self.name)


def test_wrapping_stages_nest_outermost_last_and_unwrap_cleanly() -> None:
    src = FakeSource()
    pipe = SensorPipeline(src, NoiseConfig(), latency_steps=0)
    log = src.log
    a, b = Logging("a", log), Logging("b", log)
    pipe.wrap(a)
    pipe.wrap(b)
    assert pipe.stages == (a, b)
    det = pipe.measure(None, None)  # type: ignore[arg-type]
    assert log == ["b before", "a before", "measure 0", "a after ok", "b after ok"]
    assert det.detail.endswith("ab")  # the inner stage's measurement reaches the outer
    with pytest.raises(ConfigError, match="already"):
        pipe.wrap(a)
    pipe.unwrap(a)
    assert pipe.stages == (b,) and a.inner is None and b.inner is pipe.corruption
    log.clear()
    pipe.measure(None, None)  # type: ignore[arg-type]
    assert log == ["b before", "measure 1", "b after ok"]
    with pytest.raises(ConfigError, match="not in a pipeline"):
        a.measure(None, None)  # type: ignore[arg-type]


def test_the_pipeline_delivers_through_its_buffer_and_resets_everything() -> None:
    src = FakeSource()
    pipe = SensorPipeline(src, None, latency_steps=1)
    fresh = [pipe.measure(None, None) for _ in range(3)]  # type: ignore[arg-type]
    got = [pipe.deliver(k, f) for k, f in enumerate(fresh)]
    assert got == [fresh[0], fresh[0], fresh[1]]
    pipe.reset()
    assert src.log[-1] == "reset" and len(pipe.buffer) == 0
    assert pipe.deliver(0, fresh[2]) is fresh[2]
