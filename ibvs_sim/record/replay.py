"""Read a run back from its ``.rrd`` recording, and the ``ibvs-sim replay`` command.

:func:`read_recording` rebuilds, for each controller in the file, the
:class:`~ibvs_sim.experiment.trajectory.Trajectory` of the recorded steps from the exact float64
values of ``/{c}/data`` (see :mod:`ibvs_sim.record.recording`), so the metrics and figures of a
run can be recomputed from the file alone and equal the runner's.

``ibvs-sim replay FILE.rrd`` opens the rerun viewer on the file when a display is available
(``DISPLAY`` or ``WAYLAND_DISPLAY`` set; otherwise it says so and exits with status 0);
``--summary`` prints the metrics computed from the recording (``--json``: the object of
``run --json`` plus ``status`` and ``steps``, or one such object per controller for a
``compare`` recording), ``--plots DIR`` redraws the run's figures from it
(``DIR/{controller}`` when the file holds several controllers), ``--video FILE.mp4``
writes the run's video from it (:mod:`ibvs_sim.video.replay`). A recording without a
single step is an error.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ibvs_sim.core.errors import ConfigError

if TYPE_CHECKING:
    from ibvs_sim.experiment.trajectory import Trajectory

# numpy, rerun and the recording layout are imported where used: registering the
# subcommand (every ``ibvs-sim`` start) stays cheap.

_ROW_ID = "rerun.controls.RowId"
#: Where rerun keeps a recording's name and properties (``rr.RECORDING_PROPERTIES_PATH``).
PROPERTIES_PATH = "/__properties"
#: Shape of one step of each numeric field (Np is filled in from the setup).
_SHAPES: dict[str, tuple[int, ...]] = {
    "t": (),
    "features": (4, 2),
    "depths": (4,),
    "features_true": (4, 2),
    "depths_true": (4,),
    "twist_cmd": (6,),
    "twist_measured": (6,),
    "alpha": (),
    "S": (),
    "M": (),
    "solve_time_s": (),
    "slack": (),
    "q": (6,),
    "qdot": (6,),
    "twist_realized": (6,),
    "ik_scale": (),
    "limiting_joint": (),
    "manipulability": (),
    "T_world_cam": (4, 4),
    "T_world_tag": (4, 4),
    "frame_time_s": (),
    "frame_age_s": (),
}
#: Step fields a recording may lack (written before they existed): NaN then.
_OPTIONAL = frozenset({"frame_time_s", "frame_age_s"})


@dataclass
class RecordedEpisode:
    """One controller's episode as read from a recording.

    Attributes:
        controller: Controller name (the root of its entities).
        status: "completed", "interrupted", "failed" or "running" (the writer stopped
            without saying how the episode ended).
        detail: Why it ended early (exception text), empty otherwise.
        setup: Scenario, desired features, intrinsics and controller configuration.
        trajectory: The recorded steps (None when no step was recorded).
    """

    controller: str
    status: str
    detail: str
    setup: dict[str, Any]
    trajectory: Trajectory | None

    @property
    def n_steps(self) -> int:
        """Number of recorded control steps."""
        return 0 if self.trajectory is None else len(self.trajectory.t)


@dataclass
class RecordingContents:
    """Everything :func:`read_recording` found in a file.

    Attributes:
        path: The file.
        controllers: Controllers declared when the file was opened, in order.
        episodes: Episodes that have at least their start in the file, by controller.
        truncated: The file ended in the middle of a message (the writer was killed).
        name: The recording's name ("" when it has none).
        properties: The recording properties by name (``run``, ``episode_{c}``; see
            :mod:`ibvs_sim.record.recording`), each a dict of plain values.
    """

    path: Path
    controllers: tuple[str, ...]
    episodes: dict[str, RecordedEpisode] = field(default_factory=dict)
    truncated: bool = False
    name: str = ""
    properties: dict[str, dict[str, Any]] = field(default_factory=dict)


def _column(rb: Any, name: str) -> list[Any]:
    return rb.column(name).to_pylist()


def _last_static(rows: list[dict[str, Any]], key: str, default: Any = None) -> Any:
    """The latest value of a static component (rows ordered by their rerun row id)."""
    best, best_id = default, b""
    for row in rows:
        for rid, v in zip(row.get(_ROW_ID, []), row.get(key, []), strict=False):
            if v and rid >= best_id:
                best, best_id = v[0], rid
    return best


#: Recording properties whose value is always a list.
_LIST_PROPERTIES = frozenset({"controllers"})


def _last_batch(rows: list[dict[str, Any]], key: str) -> list[Any] | None:
    """The latest value (a whole batch) of a static component, by rerun row id."""
    best, best_id = None, b""
    for row in rows:
        for rid, v in zip(row.get(_ROW_ID, []), row.get(key, []), strict=False):
            if v is not None and rid >= best_id:
                best, best_id = v, rid
    return best


def _plain(key: str, batch: list[Any] | None) -> Any:
    """A property component's value: a one-element batch becomes its element."""
    if batch is None or key in _LIST_PROPERTIES:
        return batch
    return batch[0] if len(batch) == 1 else batch


def _properties(rows: dict[str, list[dict[str, Any]]]) -> tuple[str, dict[str, dict[str, Any]]]:
    """The recording name and the named properties from the static ``/__properties`` rows."""
    name = ""
    props: dict[str, dict[str, Any]] = {}
    prefix = PROPERTIES_PATH + "/"
    for ent, batches in rows.items():
        keys = {k for b in batches for k in b if k != _ROW_ID}
        if ent == PROPERTIES_PATH:
            name = str(_last_static(batches, "RecordingInfo:name", "") or "")
        elif ent.startswith(prefix):
            props[ent[len(prefix) :]] = {
                k: _plain(k, _last_batch(batches, k)) for k in sorted(keys)
            }
    return name, props


def read_recording(path: str | Path) -> RecordingContents:
    """Read a recording written by :class:`ibvs_sim.record.recording.Recording`.

    Raises:
        ConfigError: The file is missing, not an ``.rrd`` recording, or not one of ours.
    """
    from ibvs_sim.core.extras import require_extra
    from ibvs_sim.record.recording import APP_ID

    rr = require_extra("rerun", "record")

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"recording {str(path)!r} does not exist")
    try:
        reader = rr.chunk.RrdReader(str(path))
        stores = [s for s in reader.recordings() if s.application_id == APP_ID]
    except Exception as exc:  # the reader's own error types are not public
        raise ConfigError(f"{str(path)!r} is not a readable .rrd file ({exc})") from None
    if not stores:
        raise ConfigError(f"{str(path)!r} holds no {APP_ID} recording")
    static: dict[str, list[dict[str, Any]]] = {}
    props: dict[str, list[dict[str, Any]]] = {}
    data: dict[str, list[Any]] = {}
    truncated = False
    try:
        for ch in reader.stream(store=stores[0]):
            ent = ch.entity_path
            if ch.is_static and (ent == "/recording" or ent.endswith("/meta")):
                static.setdefault(ent, []).append(ch.to_record_batch().to_pydict())
            elif ch.is_static and ent.startswith(PROPERTIES_PATH):
                rb = ch.to_record_batch()
                keep = [n for n in rb.schema.names if n != "RecordingInfo:start_time"]
                props.setdefault(ent, []).append(rb.select(keep).to_pydict())
            elif not ch.is_static and ent.endswith("/data"):
                data.setdefault(ent[: -len("/data")], []).append(ch.to_record_batch())
    except Exception:  # a file cut short by a killed writer: keep what was read
        truncated = True
    head = static.get("/recording")
    if not head:
        raise ConfigError(f"{str(path)!r} is not an ibvs_sim run recording (no /recording)")
    controllers = tuple(json.loads(_last_static(head, "controllers", "[]")))
    name, properties = _properties(props)
    out = RecordingContents(
        path=path,
        controllers=controllers,
        truncated=truncated,
        name=name,
        properties=properties,
    )
    for c in controllers:
        root = "/" + rr.escape_entity_path_part(c)
        rows = static.get(f"{root}/meta")
        if not rows:
            continue
        setup = json.loads(_last_static(rows, "setup", "{}"))
        meta = json.loads(_last_static(rows, "meta", "{}"))
        status = str(_last_static(rows, "status", "running"))
        detail = str(_last_static(rows, "detail", ""))
        tr = _trajectory(data.get(root, []), setup, meta)
        if tr is not None and status == "running":
            meta = dict(meta)
            meta.setdefault("sim_time_s", len(tr.t) * float(setup["Ts"]))
            meta.setdefault("wall_time_s", float("nan"))
            tr.meta = meta
        out.episodes[c] = RecordedEpisode(c, status, detail, setup, tr)
    return out


def _trajectory(
    batches: list[Any], setup: dict[str, Any], meta: dict[str, Any]
) -> Trajectory | None:
    """Stack the per-step rows of ``/{c}/data`` (ordered by step) into a Trajectory."""
    import numpy as np

    from ibvs_sim.experiment.trajectory import Trajectory
    from ibvs_sim.record.recording import NUMERIC_FIELDS, TEXT_FIELDS

    steps: list[int] = []
    cols: dict[str, list[Any]] = {k: [] for k in (*NUMERIC_FIELDS, *TEXT_FIELDS)}
    for rb in batches:
        steps.extend(_column(rb, "step"))
        for k in cols:
            if k in _OPTIONAL and k not in rb.schema.names:
                cols[k].extend([[float("nan")]] * rb.num_rows)
            else:
                cols[k].extend(_column(rb, k))
    if not steps:
        return None
    # first row of each step (a flush interrupted half-way and resumed may repeat rows)
    uniq, first = np.unique(np.asarray(steps), return_index=True)
    if not np.array_equal(uniq, np.arange(len(uniq))):
        raise ConfigError("the recording's steps are not 0, 1, 2, ... (a corrupt or merged file)")
    order = first
    Np = int(setup["Np"])
    shapes = dict(_SHAPES, predicted=(Np, 8))
    arrays: dict[str, Any] = {}
    for k in NUMERIC_FIELDS:
        rows = [cols[k][i] for i in order]
        a = np.array(rows, dtype=np.float64).reshape((len(rows), *shapes[k]))
        arrays[k] = a
    for k in TEXT_FIELDS:
        arrays[k] = np.array([cols[k][i][0] for i in order])
    return Trajectory(desired=np.asarray(setup["desired"], dtype=float), meta=dict(meta), **arrays)


__all__ = ["RecordedEpisode", "RecordingContents", "read_recording"]
