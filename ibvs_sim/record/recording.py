"""Rerun recordings of closed-loop runs (``ibvs-sim run|compare --record FILE.rrd``).

One file holds one rerun recording (application id ``ibvs_sim``). Every controller's
episode lives under its own root ``/{c}`` (``compare`` writes one file with one root per
controller; ``run`` one root), with the timelines ``step`` (control step k) and
``sim_time`` (k Ts):

=================================== ==========================================================
``/recording``                       static: format version, controllers (JSON list)
``/{c}/meta``                        static: ``setup`` (JSON: desired features, intrinsics,
                                     controller config), ``meta`` (the runner's meta, JSON),
                                     ``status`` ("running", "completed", "interrupted",
                                     "failed"), ``detail``; re-logged when the episode ends
``/{c}/data``                        per step: every ``Trajectory`` field, float64 and
                                     exact (what replay rebuilds from)
``/{c}/world``                       3D scene, world frame (table top z = 0, z up), m
``/{c}/world/robot/{body}``          per step: body pose; static: its geoms (boxes, capsules,
                                     cylinders)
``/{c}/world/table``                 static: the table
``/{c}/world/tag``                   per step: tag pose; static: the plate
``/{c}/world/camera``                per step: ``T_world_cam`` (OpenCV camera frame)
``/{c}/world/camera/image``          static: Pinhole (intrinsics, x right, y down, z forward)
``.../image/rgb``, ``.../depth``     per step: JPEG wrist image, PNG depth (uint16, mm);
                                     rendered runs only (``--oracle`` renders nothing)
``.../image/features/detected``      per step: corners found in this frame (px)
``.../image/features/used``          per step: features the controller was given (the
                                     measurement ``latency_steps`` periods old)
``.../image/features/true``          per step: exact projection of the corners
``.../image/features/desired``       static: desired features
``.../image/features/predicted``     per step: predicted feature paths over the horizon
``.../image/bounds``                 static: the output-bound rectangle
``/{c}/world/camera_path``           per step: the camera's path so far (at most 200 points)
``/{c}/plots/...``                   per step: feature errors (px), mean error, commanded and
                                     measured twist, alpha, S, M, solve time (ms), slack (px),
                                     manipulability
=================================== ==========================================================

The file is written as the run goes; a run that ends, is interrupted (Ctrl-C, or SIGTERM
from the command line) or fails
leaves every completed step in it and says which in ``/{c}/meta``'s ``status``.

**Recording name and properties** (rerun's recording properties, under ``/__properties``;
the viewer lists them with the recording, so a folder of files is browsable):

* the name, e.g. ``test1 fampc seed 0 rendered`` (scenario, controllers, seed, features);
* ``run``: ``scenario``, ``scenario_path``, ``controllers``, ``seed``, ``feature_source``
  ("oracle" or "rendered"), ``duration_s``, ``package`` and ``package_version``,
  ``format_version``;
* ``episode_{c}`` per controller: ``status``, ``steps`` and, once the episode has
  completed, the ``compare --json`` metrics (``rt_s``, ``settle_s``, ``itae``, ``mse``,
  ``final_error_px``, ``converged``, ...; an index that is undefined is left out).

:func:`ibvs_sim.record.replay.read_recording` reads them back (``.name``, ``.properties``).
"""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ibvs_sim.core.errors import ConfigError
from ibvs_sim.core.extras import require_extra
from ibvs_sim.core.frames import quat_wxyz_to_xyzw
from ibvs_sim.experiment.loop_hooks import LoopHook
from ibvs_sim.experiment.trajectory import STEP_FIELDS, TEXT_STEP_FIELDS
from ibvs_sim.record.columns import StepBuffer
from ibvs_sim.utils.closing import ClosesOnExit

rr = require_extra("rerun", "record")
rrb = require_extra("rerun.blueprint", "record")

if TYPE_CHECKING:
    from ibvs_sim.experiment.runner import ProgressFn, ServoLoop
    from ibvs_sim.experiment.trajectory import Trajectory

#: Version of the entity layout above.
FORMAT_VERSION = 1
#: Rerun application id of every recording.
APP_ID = "ibvs_sim"
#: Numeric per-step fields of ``/{c}/data`` (Trajectory fields, flattened).
NUMERIC_FIELDS = tuple(f for f in STEP_FIELDS if f not in TEXT_STEP_FIELDS)
#: Text per-step fields of ``/{c}/data``.
TEXT_FIELDS = TEXT_STEP_FIELDS
#: Episode statuses in ``/{c}/meta``.
END_STATUSES = ("completed", "interrupted", "failed")

_POINT_COLORS = np.array([[214, 39, 40], [44, 160, 44], [31, 119, 180], [255, 127, 14]], np.uint8)
_TWIST_NAMES = ["vx", "vy", "vz", "wx", "wy", "wz"]
_ERROR_NAMES = [f"{c}{i}" for i in range(1, 5) for c in "uv"]
_PATH_POINTS = 200


def _json(obj: Any) -> str:
    """JSON text of plain data (numpy scalars and arrays become numbers and lists)."""

    def default(o: Any) -> Any:
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
        raise TypeError(f"{type(o).__name__} is not JSON serializable")

    return json.dumps(obj, default=default)


def _part(name: str) -> str:
    return rr.escape_entity_path_part(name)


def make_blueprint(controllers: Sequence[str]) -> rrb.Blueprint:
    """Viewer layout: per controller, the wrist image and the 3D scene beside the time series.

    With several controllers each gets a tab, plus a tab comparing their mean errors.
    """
    tabs: list[Any] = []
    for c in controllers:
        r = f"/{_part(c)}"
        p = f"{r}/plots"
        tabs.append(
            rrb.Horizontal(
                rrb.Vertical(
                    rrb.Spatial2DView(origin=f"{r}/world/camera/image", name=f"{c}: wrist camera"),
                    rrb.Spatial3DView(origin=f"{r}/world", name=f"{c}: scene"),
                ),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin=f"{p}/feature_error_px", name="feature errors (px)"),
                    rrb.TimeSeriesView(
                        origin=f"{p}/twist", name="camera twist: commanded, measured"
                    ),
                    rrb.TimeSeriesView(
                        contents=[f"{p}/alpha", f"{p}/S", f"{p}/M"], name="alpha, S (px), M (px/s)"
                    ),
                    rrb.TimeSeriesView(
                        contents=[f"{p}/solve_time_ms", f"{p}/slack_px", f"{p}/manipulability"],
                        name="solve time (ms), slack (px), manipulability",
                    ),
                ),
                column_shares=[3, 2],
                name=c,
            )
        )
    if len(controllers) > 1:
        tabs.append(
            rrb.TimeSeriesView(
                contents=[f"/{_part(c)}/plots/mean_error_px" for c in controllers],
                name="mean pixel error, every controller",
            )
        )
    root = tabs[0] if len(tabs) == 1 else rrb.Tabs(*tabs)
    return rrb.Blueprint(root, collapse_panels=True)


def _geom_archetypes(model: Any, body_id: int) -> list[Any]:
    """Static shapes (in the body frame) of a MuJoCo body's visible geoms."""
    import mujoco

    gt = mujoco.mjtGeom
    boxes: dict[str, list] = {"half_sizes": [], "centers": [], "quaternions": [], "colors": []}
    caps: dict[str, list] = {
        "lengths": [],
        "radii": [],
        "translations": [],
        "quaternions": [],
        "colors": [],
    }
    cyls: dict[str, list] = {
        "lengths": [],
        "radii": [],
        "centers": [],
        "quaternions": [],
        "colors": [],
    }
    for g in np.flatnonzero(model.geom_bodyid == body_id):
        typ, size = int(model.geom_type[g]), model.geom_size[g]
        mat = int(model.geom_matid[g])
        rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
        color = np.round(np.clip(rgba, 0, 1) * 255).astype(np.uint8)
        pos = model.geom_pos[g]
        quat = quat_wxyz_to_xyzw(model.geom_quat[g])
        if typ == gt.mjGEOM_BOX:
            boxes["half_sizes"].append(size)
            boxes["centers"].append(pos)
            boxes["quaternions"].append(quat)
            boxes["colors"].append(color)
        elif typ == gt.mjGEOM_CAPSULE:
            import scipy.spatial.transform as st

            axis = st.Rotation.from_quat(quat).as_matrix()[:, 2]
            caps["lengths"].append(2 * size[1])
            caps["radii"].append(size[0])
            caps["translations"].append(pos - axis * size[1])  # rerun: from the start cap
            caps["quaternions"].append(quat)
            caps["colors"].append(color)
        elif typ == gt.mjGEOM_CYLINDER:
            cyls["lengths"].append(2 * size[1])
            cyls["radii"].append(size[0])
            cyls["centers"].append(pos)
            cyls["quaternions"].append(quat)
            cyls["colors"].append(color)
    out: list[Any] = []
    if boxes["centers"]:
        out.append(rr.Boxes3D(**boxes, fill_mode="solid"))
    if caps["lengths"]:
        out.append(rr.Capsules3D(**caps, fill_mode="solid"))
    if cyls["lengths"]:
        out.append(rr.Cylinders3D(**cyls, fill_mode="solid"))
    return out


def _encode_jpeg(rgb: NDArray[np.uint8], quality: int) -> bytes:
    """JPEG bytes of an RGB image (H, W, 3)."""
    import cv2

    ok, buf = cv2.imencode(
        ".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


def _encode_depth_png(depth: NDArray[np.float32]) -> bytes:
    """16-bit PNG bytes of a metric depth image (H, W), in mm (0 where there is no depth)."""
    import cv2

    mm = np.where(np.isfinite(depth), np.clip(np.rint(depth * 1000.0), 0, 65535), 0)
    # zlib level 1, "up" row filter, run-length matching: on these depth images about half
    # the CPU time of OpenCV's defaults and a third of their size (1.6 ms, 19 kB a frame)
    fast = [
        cv2.IMWRITE_PNG_COMPRESSION,
        1,
        cv2.IMWRITE_PNG_FILTER,
        cv2.IMWRITE_PNG_FILTER_UP,
        cv2.IMWRITE_PNG_STRATEGY,
        cv2.IMWRITE_PNG_STRATEGY_RLE,
    ]
    ok, buf = cv2.imencode(".png", mm.astype(np.uint16), fast)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def _strip(points: NDArray[np.float64], n_max: int = _PATH_POINTS) -> NDArray[np.float64]:
    """At most ``n_max`` points of a path, evenly strided, always ending at the last one."""
    stride = max(1, -(-len(points) // n_max))
    out = points[::stride]
    if stride > 1 and (len(points) - 1) % stride:
        out = np.vstack([out, points[-1:]])
    return out


class Recording(ClosesOnExit):
    """An ``.rrd`` file being written; one episode per controller.

    Args:
        path: File to write (``.rrd``); its folder must exist.
        controllers: Controllers whose episodes will be recorded (one root each).
        jpeg_quality: Quality of the wrist images (1-100).
        depth: Also record the depth image of every rendered frame.
        flush_every: Steps held in memory before they are written (an interrupted or
            failed run writes the held steps before it ends; a killed process loses them).

    Use as a context manager (or call :meth:`close`): the file is complete after it.
    """

    def __init__(
        self,
        path: str | Path,
        controllers: Sequence[str],
        *,
        jpeg_quality: int = 85,
        depth: bool = True,
        flush_every: int = 25,
    ) -> None:
        self.path = Path(path)
        if self.path.suffix != ".rrd":
            raise ConfigError(f"record file {str(self.path)!r} must end in .rrd")
        if not self.path.parent.is_dir():
            raise ConfigError(f"record file {str(self.path)!r}: folder does not exist")
        if not 1 <= int(jpeg_quality) <= 100:
            raise ConfigError(f"jpeg_quality={jpeg_quality!r} must be in 1..100")
        if not controllers or len(set(controllers)) != len(controllers):
            raise ConfigError(f"controllers={list(controllers)!r} must be distinct and not empty")
        self.controllers = tuple(str(c) for c in controllers)
        self.jpeg_quality = int(jpeg_quality)
        self.depth = bool(depth)
        if int(flush_every) < 1:
            raise ConfigError(f"flush_every={flush_every!r} must be a positive number of steps")
        self.flush_every = int(flush_every)
        self.stream = rr.RecordingStream(APP_ID, recording_id=str(uuid.uuid4()))
        self.stream.set_log_time_enabled(False)
        self.stream.set_log_tick_enabled(False)
        self.stream.save(self.path, default_blueprint=make_blueprint(self.controllers))
        self.stream.log(
            "recording",
            rr.AnyValues(format_version=FORMAT_VERSION, controllers=_json(self.controllers)),
            static=True,
        )
        self._named = False
        self._closed = False

    def describe(self, loop: ServoLoop, duration_s: float | None) -> None:
        """Name the recording and send its ``run`` property (once, from the first episode)."""
        if self._named:
            return
        self._named = True
        from ibvs_sim import __version__

        sc = loop.scenario
        features = "oracle" if loop.oracle else "rendered"
        self.stream.send_recording_name(
            f"{sc.name} {'+'.join(self.controllers)} seed {loop.seed} {features}"
        )
        run = {
            "scenario": sc.name,
            "scenario_path": str(sc.path) if sc.path else "",
            "controllers": list(self.controllers),
            "seed": int(loop.seed),
            "feature_source": features,
            "duration_s": float(sc.duration_s if duration_s is None else duration_s),
            "package": "ibvs_sim",
            "package_version": __version__,
            "format_version": FORMAT_VERSION,
        }
        # (rerun types AnyValues components by name, process-wide: these names differ from
        # those of /{c}/data and /{c}/meta, or one of them would be refused)
        self.stream.send_property("run", rr.AnyValues(**run))

    def record(
        self,
        loop: ServoLoop,
        duration_s: float | None = None,
        progress: ProgressFn | None = None,
    ) -> Trajectory:
        """Run ``loop`` (as :meth:`ServoLoop.run`) and record every step; returns its trajectory.

        A KeyboardInterrupt or an exception is re-raised after the episode's status is
        written ("interrupted" or "failed").
        """
        ep = EpisodeRecorder(self, loop)
        try:
            self.describe(loop, duration_s)
            ep.attach()
            tr = loop.run(duration_s, progress)
        except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (ibvs_sim.utils.signals.Terminated)
            ep.end("interrupted", str(exc) or type(exc).__name__)
            raise
        except BaseException as exc:
            ep.end("failed", f"{type(exc).__name__}: {exc}")
            raise
        finally:
            ep.detach()
        ep.end("completed", meta=tr.meta, trajectory=tr)
        return tr

    def close(self) -> None:
        """Flush and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self.stream.flush()
        self.stream.disconnect()


class EpisodeRecorder(LoopHook):
    """Records one :class:`~ibvs_sim.experiment.runner.ServoLoop` episode into a :class:`Recording`.

    A :class:`~ibvs_sim.experiment.loop_hooks.LoopHook`: :meth:`attach` adds it to the
    loop; :meth:`on_measure` keeps this frame's detection, :meth:`before_act` the state
    each step starts from, :meth:`on_step` queues the step; :meth:`detach` takes it off.
    """

    def __init__(self, recording: Recording, loop: ServoLoop) -> None:
        name = loop.controller_name
        if name not in recording.controllers:
            raise ConfigError(
                f"controller {name!r} was not declared for {recording.path}; "
                f"declared: {', '.join(recording.controllers)}"
            )
        self.rec = recording
        self.stream = recording.stream
        self.loop = loop
        self.root = f"/{_part(name)}"
        self.n_steps = 0
        self._pre: dict[str, Any] = {}
        self._fresh = None
        self._path: list[NDArray[np.float64]] = []
        self._wall0 = time.perf_counter()
        self.buffer = StepBuffer(self.stream, recording.flush_every)
        from ibvs_sim.sim.target import TAG_BODY

        m = loop.model
        self._tag_id = m.body(TAG_BODY).id
        self._bodies = [
            b for b in range(1, m.nbody) if b != self._tag_id and np.any(m.geom_bodyid == b)
        ]
        self._body_parts = [_part(m.body(b).name) for b in self._bodies]

    # ------------------------------------------------------------------ wiring

    def attach(self) -> None:
        """Hook into the loop and log the static part of the episode."""
        self.loop.add_hook(self)
        self._wall0 = time.perf_counter()
        self._log_static()
        self._send_episode_property("running", None)

    def detach(self) -> None:
        """Take the hook off the loop."""
        self.loop.remove_hook(self)

    def on_measure(self, loop: ServoLoop, measurement: Any) -> None:
        """Keep this step's fresh measurement (its detected corners go with the image)."""
        self._fresh = measurement

    def before_act(self, loop: ServoLoop) -> None:
        """Capture the state the step starts from (see :meth:`_capture_pre`)."""
        self._capture_pre()

    # ------------------------------------------------------------------ capture

    def _capture_pre(self) -> None:
        """Body poses before the step (the row's camera and tag poses are pre-step too)."""
        d = self.loop.data
        self._pre = {
            "xpos": d.xpos[self._bodies].copy(),
            "xmat": d.xmat[self._bodies].reshape(-1, 3, 3).copy(),
        }

    # ------------------------------------------------------------------ static

    def _setup(self) -> dict[str, Any]:
        loop = self.loop
        sc = loop.scenario
        K = sc.intrinsics
        cfg = asdict(sc.controller)
        return {
            "scenario": sc.name,
            "scenario_path": sc.path,
            "controller": loop.controller_name,
            "robot": loop.robot.name,
            "seed": loop.seed,
            "oracle": loop.oracle,
            "tag_side_m": loop.tag.side_m,
            "Ts": loop.Ts,
            "Np": sc.controller.Np,
            "desired": np.asarray(sc.desired_px, dtype=float).tolist(),
            "initial": np.asarray(sc.initial_px, dtype=float).tolist(),
            "intrinsics": {k: getattr(K, k) for k in ("fx", "fy", "cx", "cy", "width", "height")},
            "controller_config": cfg,
            "meta": self._start_meta(),
        }

    def _start_meta(self) -> dict[str, Any]:
        """The runner's meta keys with what is known before the run."""
        return self.loop.static_meta()

    def _log_meta(self, status: str, detail: str, meta: dict[str, Any]) -> None:
        self.stream.log(
            f"{self.root}/meta",
            rr.AnyValues(
                setup=_json(self._setup_cache),
                meta=_json(meta),
                status=status,
                detail=detail,
                n_steps=self.n_steps,
            ),
            static=True,
        )

    def _log_static(self) -> None:
        s, r, loop = self.stream, self.root, self.loop
        self._setup_cache = self._setup()
        self._log_meta("running", "", self._setup_cache["meta"])
        m = loop.model
        s.log(f"{r}/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for b in self._bodies:
            for arch in _geom_archetypes(m, b):
                s.log(f"{r}/world/robot/{_part(m.body(b).name)}", arch, static=True)
        for arch in _geom_archetypes(m, 0):  # the table (the floor plane is left out)
            s.log(f"{r}/world/table", arch, static=True)
        tag = loop.tag
        side = tag.side_m
        s.log(
            f"{r}/world/tag",
            rr.Boxes3D(
                half_sizes=[[side * 0.625, side * 0.625, 0.002], [side / 2, side / 2, 0.0002]],
                centers=[[0, 0, -0.002], [0, 0, 0.0002]],
                colors=[[235, 235, 235], [20, 20, 20]],
                fill_mode="solid",
            ),
            static=True,
        )
        K = loop.scenario.intrinsics
        img = f"{r}/world/camera/image"
        s.log(
            img,
            rr.Pinhole(
                image_from_camera=K.K,
                resolution=[K.width, K.height],
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.08,
            ),
            static=True,
        )
        cfg = loop.scenario.controller
        u0, u1, v0, v1 = cfg.u_min_px, cfg.u_max_px, cfg.v_min_px, cfg.v_max_px
        s.log(
            f"{img}/bounds",
            rr.LineStrips2D(
                [[[u0, v0], [u1, v0], [u1, v1], [u0, v1], [u0, v0]]],
                colors=[[255, 255, 0]],
                labels=["output bounds"],
            ),
            static=True,
        )
        s.log(
            f"{img}/features/desired",
            rr.Points2D(
                np.asarray(loop.scenario.desired_px, dtype=float),
                colors=_POINT_COLORS,
                radii=6.0,
                labels=[f"p{i}*" for i in range(1, 5)],
            ),
            static=True,
        )
        styles = {
            "detected": rr.Points2D.from_fields(colors=_POINT_COLORS, radii=3.0),
            "used": rr.Points2D.from_fields(
                colors=_POINT_COLORS, radii=5.0, labels=["p1", "p2", "p3", "p4"]
            ),
            "true": rr.Points2D.from_fields(colors=[[255, 255, 255]], radii=1.5),
            "predicted": rr.LineStrips2D.from_fields(colors=_POINT_COLORS, radii=1.0),
        }
        for name, arch in styles.items():
            s.log(f"{img}/features/{name}", arch, static=True)
        s.log(
            f"{r}/world/camera_path",
            rr.LineStrips3D.from_fields(colors=[[255, 0, 255]], radii=0.002),
            static=True,
        )
        p = f"{r}/plots"
        s.log(f"{p}/feature_error_px", rr.SeriesLines(names=_ERROR_NAMES), static=True)
        for kind in ("cmd", "measured"):
            names = [f"{n} {kind}" for n in _TWIST_NAMES]
            s.log(f"{p}/twist/{kind}", rr.SeriesLines(names=names), static=True)

    # ------------------------------------------------------------------ per step

    def on_step(self, loop: ServoLoop, k: int) -> None:
        """The runner's ``on_step`` hook: queue step ``k`` (called after the step)."""
        r = self.root
        row = loop.last_row
        data = {
            name: str(v) if name in TEXT_FIELDS else np.array(v, dtype=float)
            for name, v in row.items()
        }
        for name in ("t", "alpha", "S", "M", "solve_time_s", "slack", "manipulability"):
            data[name] = float(row[name])
        pre = {**data, **self._pre}
        t, out = data["t"], loop.last_output
        feats, pred, twist = data["features"], data["predicted"], data["twist_cmd"]
        items: dict[str, tuple[str, Any]] = {f"{r}/data": ("any", data)}
        self._scene_items(items, pre)
        self._image_items(items, loop, feats, pred)
        self._plot_items(items, loop, out, twist, pre)
        self.buffer.add(k, t, items)  # one append: a step is queued whole or not at all
        self.n_steps = k + 1

    def _scene_items(self, items: dict[str, tuple[str, Any]], pre: dict[str, Any]) -> None:
        r = self.root
        for i, name in enumerate(self._body_parts):
            items[f"{r}/world/robot/{name}"] = ("transform", (pre["xpos"][i], pre["xmat"][i]))
        T_tag, T_cam = pre["T_world_tag"], pre["T_world_cam"]
        items[f"{r}/world/tag"] = ("transform", (T_tag[:3, 3], T_tag[:3, :3]))
        items[f"{r}/world/camera"] = ("transform", (T_cam[:3, 3], T_cam[:3, :3]))
        self._path.append(T_cam[:3, 3].copy())
        items[f"{r}/world/camera_path"] = ("strips3d", [_strip(np.array(self._path))])

    def _image_items(
        self, items: dict[str, tuple[str, Any]], loop: ServoLoop, feats: NDArray, pred: NDArray
    ) -> None:
        img = f"{self.root}/world/camera/image"
        frame = loop.source.last_frame
        if frame is not None:
            rgb, depth = frame
            items[f"{img}/rgb"] = ("jpeg", _encode_jpeg(rgb, self.rec.jpeg_quality))
            if self.rec.depth:
                items[f"{img}/depth"] = ("depth_png", _encode_depth_png(depth))
        fresh = self._fresh
        det = np.zeros((0, 2))
        if fresh is not None:
            c = np.asarray(fresh.corners_px, dtype=float)
            det = c[np.all(np.isfinite(c), axis=1)]
        items[f"{img}/features/detected"] = ("points2d", det)
        items[f"{img}/features/true"] = ("points2d", loop.last_row["features_true"])
        ok = bool(np.all(np.isfinite(feats)))
        items[f"{img}/features/used"] = ("points2d", feats if ok else np.zeros((0, 2)))
        strips: list[NDArray] = []
        if ok and np.all(np.isfinite(pred)):
            P = pred.reshape(-1, 4, 2)
            strips = [np.vstack([feats[i], P[:, i]]) for i in range(4)]
        items[f"{img}/features/predicted"] = ("strips2d", strips)

    def _plot_items(
        self,
        items: dict[str, tuple[str, Any]],
        loop: ServoLoop,
        out: Any,
        twist: NDArray,
        pre: dict[str, Any],
    ) -> None:
        p = f"{self.root}/plots"
        err = pre["features_true"] - np.asarray(loop.scenario.desired_px, dtype=float)
        items[f"{p}/feature_error_px"] = ("scalars", err.reshape(-1))
        items[f"{p}/mean_error_px"] = ("scalars", float(np.linalg.norm(err, axis=1).mean()))
        items[f"{p}/twist/cmd"] = ("scalars", twist)
        items[f"{p}/twist/measured"] = ("scalars", pre["twist_measured"])
        for name, v in (
            ("alpha", out.alpha),
            ("S", out.S),
            ("M", out.M),
            ("solve_time_ms", 1e3 * out.solve_time_s),
            ("slack_px", out.slack),
            ("manipulability", pre["manipulability"]),
        ):
            if np.isfinite(v):
                items[f"{p}/{name}"] = ("scalars", float(v))

    # ------------------------------------------------------------------ end

    def end(
        self,
        status: str,
        detail: str = "",
        meta: dict[str, Any] | None = None,
        trajectory: Trajectory | None = None,
    ) -> None:
        """Write the episode's end status (and the runner's meta when it completed); with
        the ``trajectory``, its metrics go into the ``episode_{c}`` property."""
        if status not in END_STATUSES:
            raise ConfigError(f"status={status!r} must be one of {END_STATUSES}")
        if meta is None:
            meta = dict(self._setup_cache["meta"])
            meta["sim_time_s"] = self.n_steps * self.loop.Ts
            meta["wall_time_s"] = time.perf_counter() - self._wall0
        self.buffer.flush()
        self._log_meta(status, detail, dict(meta))
        self._send_episode_property(status, trajectory)
        self.stream.flush()

    def _send_episode_property(self, status: str, trajectory: Trajectory | None) -> None:
        """The ``episode_{c}`` recording property: status, steps and final metrics."""
        values: dict[str, Any] = {"status": status, "steps": int(self.n_steps)}
        if trajectory is not None:
            from ibvs_sim.experiment.summary import compare_summary

            for k, v in compare_summary(trajectory).items():
                if k in ("scenario", "controller") or v is None:
                    continue
                if isinstance(v, float) and not np.isfinite(v):
                    continue
                values[k] = v
        name = f"episode_{self.loop.controller_name}"
        self.stream.send_property(name, rr.AnyValues(**values))


__all__ = [
    "APP_ID",
    "END_STATUSES",
    "FORMAT_VERSION",
    "NUMERIC_FIELDS",
    "TEXT_FIELDS",
    "EpisodeRecorder",
    "Recording",
    "make_blueprint",
]
