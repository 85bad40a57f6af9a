"""Streaming solves and actuator paths to Rerun (rerun-sdk 0.41).

Every ``RerunLogger`` owns its ``rr.RecordingStream``: nothing here touches Rerun's global or
thread-local recording, so several loggers can coexist in one process.

Entity paths (base frame, metres):

- ``robot/tube_<i>``: the exposed part s in [0, l_i] of tube i (0 = innermost) as a 3-D line strip
  whose radius is the tube's outer radius, in a fixed colour per tube (``TUBE_COLORS``);
- ``robot/transitions``: backbone points at the tube tips and the starts of curvature;
- ``robot/corners``: model corner points if the solution carries them (``extras`` key with "corner");
- ``robot/loads/...``: arrows at the points of application, ``force_scale`` metres per newton,
  labelled with the force in newtons;
- ``robot/tip``: the tip frame (``Transform3D`` + ``TransformAxes3D``);
- ``robot/tip_trajectory``, ``robot/snaps``: the tip path so far and the steps flagged as snaps;
- scalars: ``stats/residual_norm``, ``stats/iterations``, ``stats/solve_time_s``,
  ``stats/stability_margin``, ``stats/snap``, ``tip/x|y|z`` [m], ``torsion/proximal/tube_<i>`` and
  ``torsion/distal/tube_<i>`` [1/m].

Paths are sent as whole time series (``send_columns``), one chunk per entity and block of steps;
single solutions row by row.

Timelines: ``step`` (sequence, the path step) and ``path_s`` (the actuator-space path length of
``ctr_casadi.paths``). Rerun timelines are integer-valued, so ``path_s`` is logged as a *duration*
timeline in which one second stands for one metre of path (nanosecond = nanometre resolution).
"""

from __future__ import annotations

import math
import uuid

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..description.robot import Robot
from ..description.validation import count, positive
from ..models.solution import Solution
from .rerun_sinks import RerunSink, ViewerUnavailable, check_connection, wait_for_viewer

#: Fixed colour of tube i (RGB), innermost first; repeats after six tubes.
TUBE_COLORS = (
    (230, 85, 13),
    (49, 130, 189),
    (49, 163, 84),
    (117, 107, 177),
    (222, 45, 38),
    (99, 99, 99),
)


def tube_color(index: int) -> tuple[int, int, int]:
    """The fixed colour of tube ``index`` (0 = innermost)."""
    return TUBE_COLORS[index % len(TUBE_COLORS)]


def default_blueprint(robot: Robot) -> rrb.Blueprint:
    """A 3-D view of the robot beside time series of the tip, torsions and solver statistics."""
    del robot  # same layout for every robot; kept in the signature for per-robot layouts later
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="robot", name="robot"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="tip", name="tip position [m]"),
                rrb.TimeSeriesView(origin="torsion", name="torsion [1/m]"),
                rrb.TimeSeriesView(origin="stats", contents="stats/stability_margin", name="stability margin"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin="stats", contents="stats/iterations", name="iterations"),
                    rrb.TimeSeriesView(origin="stats", contents="stats/residual_norm", name="residual"),
                    rrb.TimeSeriesView(origin="stats", contents="stats/solve_time_s", name="solve time [s]"),
                ),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _point_at(solution: Solution, s: float) -> np.ndarray:
    """Backbone position at arc length s (linear interpolation between stored points)."""
    return np.array([np.interp(s, solution.arc_length, solution.backbone[:, j]) for j in range(3)])


#: Archetype, and the fields that carry one value per instance (the others one per row).
_ARCHETYPES = {"strips": rr.LineStrips3D, "points": rr.Points3D, "arrows": rr.Arrows3D,
               "transform": rr.Transform3D, "scalar": rr.Scalars}


class _Entity:
    """What one entity receives at one time: an archetype kind and its fields, every field with
    the same number of instances (per-row values such as a colour are repeated), so that the rows
    of a path concatenate into columns."""

    __slots__ = ("kind", "fields", "instances")

    def __init__(self, kind: str, instances: int, **fields):
        self.kind, self.instances, self.fields = kind, instances, fields

    def archetype(self):
        return _ARCHETYPES[self.kind](**self.fields)


class RerunLogger:
    """Logs solutions and paths of one robot to its own Rerun recording stream.

    A single solution is logged row by row (``log_solution``). Paths are bulk data: their steps
    are buffered and sent as whole time series with ``send_columns`` — at the end of
    ``log_path``, or every ``block_size`` steps while streaming live with ``log_step`` (and on
    ``flush``/``close``) — so that a recording has one chunk per entity and block, not one per
    step and entity."""

    def __init__(
        self,
        robot: Robot,
        sink: RerunSink | None = None,
        *,
        application_id: str = "ctr_casadi",
        recording_id: str | None = None,
        force_scale: float = 0.1,
        send_blueprint: bool = True,
        block_size: int = 100,
    ):
        """``sink`` None keeps the data in the stream's buffer (attach a sink later with
        ``attach``); ``force_scale`` is the arrow length per newton [m/N]; ``block_size`` the
        steps buffered before a columnar send while streaming."""
        if not isinstance(robot, Robot):
            raise ValueError(f"robot must be a ctr_casadi.Robot, got {type(robot).__name__}")
        self.force_scale = positive()("force_scale", force_scale)
        self.block_size = count(1)("block_size", block_size)
        self.robot = robot
        self.blueprint = default_blueprint(robot) if send_blueprint else None
        self.recording = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
        self.server_uri: str | None = None
        self._trail: list[np.ndarray] = []
        self._snap_points: list[np.ndarray] = []
        self._pending: list[tuple[int, float | None, dict]] = []
        self._static_sent = False
        if sink is not None:
            self.attach(sink)

    def attach(self, sink: RerunSink) -> str | None:
        """Send the recording (and the default blueprint) to ``sink``."""
        self.server_uri = sink.attach(self.recording, self.blueprint)
        return self.server_uri

    # --- what one solution shows -------------------------------------------------------
    def _frame(self, solution: Solution, stability_margin: float | None) -> dict:
        """{entity path: _Entity} of one solution (module docstring)."""
        if not isinstance(solution, Solution):
            raise ValueError(f"solution must be a ctr_casadi.Solution, got {type(solution).__name__}")
        if solution.actuation is None:
            raise ValueError("solution.actuation must be set (solutions from model.solve carry it)")
        tips = solution.actuation.tip_arc_lengths(self.robot)
        frame = {}
        for i, tube in enumerate(self.robot.tubes):
            frame[f"robot/tube_{i}"] = _Entity("strips", 1, strips=[self._tube_points(solution, tips[i])],
                                               radii=[tube.outer_diameter / 2.0], colors=[tube_color(i)])
        frame["robot/transitions"] = self._transitions(solution, tips)
        corners = self._corners(solution)
        if corners is not None:
            frame["robot/corners"] = corners
        frame.update(self._loads(solution, tips))
        frame["robot/tip"] = _Entity("transform", 1, translation=[solution.tip_position],
                                     mat3x3=[solution.tip_rotation])
        frame.update(self._scalars(solution, tips, stability_margin))
        return frame

    @staticmethod
    def _tube_points(solution, tip) -> np.ndarray:
        s = solution.arc_length
        inside = s <= tip + 1e-12
        points = solution.backbone[inside]
        if s[inside][-1] < tip - 1e-12:  # the tip fell between stored points
            points = np.vstack([points, _point_at(solution, tip)])
        return points

    def _transitions(self, solution, tips) -> _Entity:
        points, labels = [], []
        for i, (tube, beta) in enumerate(zip(self.robot.tubes, solution.actuation.beta)):
            points.append(_point_at(solution, tips[i]))
            labels.append(f"tip {i}")
            start_of_curve = tube.straight_length - beta
            if tube.curved_length > 0 and 0.0 < start_of_curve < tips[i]:
                points.append(_point_at(solution, start_of_curve))
                labels.append(f"curve {i}")
        k = len(points)
        return _Entity("points", k, positions=points, radii=[0.0006] * k, labels=labels, colors=[(40, 40, 40)] * k)

    @staticmethod
    def _corners(solution) -> _Entity | None:
        for key, value in solution.extras.items():
            if "corner" not in key:
                continue
            corners = np.asarray(value, dtype=float)
            if corners.ndim == 2 and corners.shape[0] == 3 and corners.shape[1] != 3:
                corners = corners.T
            if corners.ndim == 2 and corners.shape[1] == 3:
                k = len(corners)
                return _Entity("points", k, positions=corners, radii=[0.0005] * k, colors=[(20, 20, 20)] * k)
        return None

    def _loads(self, solution, tips) -> dict:
        loads, frame = solution.loads, {}
        if loads is None:
            return frame
        for i, force in loads.tip_forces.items():
            frame[f"robot/loads/tip_force_{i}"] = self._arrows([_point_at(solution, tips[i])], [force])
        for k, (s, force) in enumerate(loads.point_forces):
            frame[f"robot/loads/point_force_{k}"] = self._arrows([_point_at(solution, s)], [force])
        if loads.distributed_force is not None:
            samples = np.linspace(0.0, tips[0], 6)[1:]
            per_length = np.asarray(loads.distributed_force)
            labels = [f"{np.linalg.norm(per_length):.3g} N/m"] + [""] * (len(samples) - 1)
            frame["robot/loads/distributed_force"] = _Entity(
                "arrows", len(samples), origins=[_point_at(solution, s) for s in samples],
                vectors=[per_length * self.force_scale * 0.01] * len(samples), labels=labels,
                colors=[(200, 0, 200)] * len(samples))
        if loads.gravity is not None:
            g = np.asarray(loads.gravity)
            frame["robot/loads/gravity"] = _Entity(
                "arrows", 1, origins=[_point_at(solution, tips[0] / 2)],
                vectors=[g / max(np.linalg.norm(g), 1e-12) * 0.01], labels=[f"g = {np.linalg.norm(g):.3g} m/s^2"],
                colors=[(120, 120, 120)])
        return frame

    def _arrows(self, origins, forces) -> _Entity:
        forces = [np.asarray(f, dtype=float) for f in forces]
        return _Entity("arrows", len(forces), origins=origins, vectors=[f * self.force_scale for f in forces],
                       labels=[f"{np.linalg.norm(f):.3g} N" for f in forces], colors=[(200, 0, 0)] * len(forces))

    def _scalars(self, solution, tips, stability_margin) -> dict:
        values = {
            "stats/residual_norm": solution.residual_norm,
            "stats/iterations": solution.iterations,
            "stats/solve_time_s": solution.solve_time_s,
        }
        if stability_margin is not None and math.isfinite(stability_margin):
            values["stats/stability_margin"] = stability_margin
        for axis, value in zip("xyz", solution.tip_position):
            values[f"tip/{axis}"] = value
        for i in range(self.robot.n_tubes):
            values[f"torsion/proximal/tube_{i}"] = solution.torsion[0, i]
            values[f"torsion/distal/tube_{i}"] = np.interp(tips[i], solution.arc_length, solution.torsion[:, i])
        return {entity: _Entity("scalar", 1, scalars=[float(value)]) for entity, value in values.items()}

    # --- sending -----------------------------------------------------------------------
    def _send_static(self) -> None:
        if not self._static_sent:
            self.recording.log("robot/tip", rr.TransformAxes3D(axis_length=0.01), static=True)
            self._static_sent = True

    def log_solution(self, solution: Solution, *, step: int | None = None, path_s: float | None = None,
                     stability_margin: float | None = None) -> None:
        """Log the shape, loads, tip frame and scalars of one solution, row by row (at
        ``step``/``path_s`` if given)."""
        frame = self._frame(solution, stability_margin)
        self._send_static()
        rec = self.recording
        if step is not None:
            rec.set_time("step", sequence=int(step))
        if path_s is not None:
            rec.set_time("path_s", duration=float(path_s))
        for entity, item in frame.items():
            rec.log(entity, item.archetype())

    def _buffer(self, index: int, path_s: float | None, frame: dict) -> None:
        self._pending.append((int(index), None if path_s is None else float(path_s), frame))
        if len(self._pending) >= self.block_size:
            self._send_pending()

    def _send_pending(self) -> None:
        """Send the buffered steps as columns: one ``send_columns`` per entity."""
        if not self._pending:
            return
        self._send_static()
        by_entity: dict[str, list] = {}
        for index, path_s, frame in self._pending:
            for entity, item in frame.items():
                by_entity.setdefault(entity, []).append((index, path_s, item))
        for entity, rows in by_entity.items():
            indexes = [rr.TimeColumn("step", sequence=[r[0] for r in rows])]
            if all(r[1] is not None for r in rows):
                indexes.append(rr.TimeColumn("path_s", duration=[r[1] for r in rows]))
            first = rows[0][2]
            fields = {name: [v for r in rows for v in r[2].fields[name]] for name in first.fields}
            columns = _ARCHETYPES[first.kind].columns(**fields).partition([r[2].instances for r in rows])
            self.recording.send_columns(entity, indexes=indexes, columns=columns)
        self._pending = []

    # --- sequences ----------------------------------------------------------------------
    def log_step(self, step) -> None:
        """Log one ``ctr_casadi.apps.paths.PathStep`` on the ``step`` and ``path_s`` timelines
        (buffered: sent every ``block_size`` steps and on ``flush``/``close``)."""
        margin = step.stability_margin if math.isfinite(step.stability_margin) else None
        frame = self._frame(step.solution, margin)
        self._trail.append(step.solution.tip_position)
        frame["robot/tip_trajectory"] = _Entity("strips", 1, strips=[np.array(self._trail)], radii=[0.0002],
                                                colors=[(90, 90, 90)])
        frame["stats/snap"] = _Entity("scalar", 1, scalars=[1.0 if step.snap else 0.0])
        if step.snap:
            self._snap_points.append(step.solution.tip_position)
            k = len(self._snap_points)
            frame["robot/snaps"] = _Entity("points", k, positions=list(self._snap_points), radii=[0.0015] * k,
                                           colors=[(255, 0, 0)] * k)
        self._buffer(step.index, step.path_s, frame)

    def log_path(self, result) -> None:
        """Log every step of a ``ctr_casadi.apps.paths.PathResult`` as whole time series."""
        for step in result.steps:
            self.log_step(step)
        self._send_pending()

    def log_sequence(self, solutions, path_s=None, stability_margins=None) -> None:
        """Log plain solutions as steps 0, 1, ... (``path_s``/``stability_margins``: one per solution)."""
        solutions = list(solutions)
        for name, values in (("path_s", path_s), ("stability_margins", stability_margins)):
            if values is not None and len(values) != len(solutions):
                raise ValueError(f"{name} must have one value per solution ({len(solutions)}), got {len(values)}")
        for k, solution in enumerate(solutions):
            margin = None if stability_margins is None else stability_margins[k]
            margin = margin if margin is not None and math.isfinite(margin) else None
            self._buffer(k, None if path_s is None else path_s[k], self._frame(solution, margin))
        self._send_pending()

    def flush(self) -> None:
        """Send the buffered steps and flush the stream (``ViewerUnavailable`` if a live viewer
        stopped answering)."""
        self._send_pending()
        check_connection(self.recording, "the Rerun sink")

    def close(self) -> None:
        """Flush and disconnect (finishes an .rrd file)."""
        self.flush()
        self.recording.disconnect()

    def __enter__(self) -> "RerunLogger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# RerunSink, ViewerUnavailable and wait_for_viewer live in rerun_sinks; re-exported here because
# a logger is where users meet them.
__all__ = ["RerunLogger", "RerunSink", "TUBE_COLORS", "ViewerUnavailable", "default_blueprint", "tube_color",
           "wait_for_viewer"]
