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

Timelines: ``step`` (sequence, the path step) and ``path_s`` (the actuator-space path length of
``ctr_casadi.paths``). Rerun timelines are integer-valued, so ``path_s`` is logged as a *duration*
timeline in which one second stands for one metre of path (nanosecond = nanometre resolution).
"""

from __future__ import annotations

import math
import sys
import uuid
from dataclasses import dataclass

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..description.robot import Robot
from ..models.solution import Solution

#: Fixed colour of tube i (RGB), innermost first; repeats after six tubes.
TUBE_COLORS = (
    (230, 85, 13),
    (49, 130, 189),
    (49, 163, 84),
    (117, 107, 177),
    (222, 45, 38),
    (99, 99, 99),
)

_SINK_KINDS = ("save", "spawn", "serve")


def tube_color(index: int) -> tuple[int, int, int]:
    """The fixed colour of tube ``index`` (0 = innermost)."""
    return TUBE_COLORS[index % len(TUBE_COLORS)]


@dataclass(frozen=True)
class RerunSink:
    """Where a recording goes: an .rrd file, a spawned viewer, or a gRPC (+ web viewer) server."""

    kind: str
    """"save" (write ``path``), "spawn" (start a native viewer) or "serve" (gRPC server)."""
    path: str | None = None
    """The .rrd file of a "save" sink."""
    grpc_port: int | None = None
    """Port of a "serve" sink's gRPC server (None: Rerun's default)."""
    web_viewer: bool = True
    """For "serve": also serve the web viewer, connected to the gRPC server."""

    def __post_init__(self):
        if self.kind not in _SINK_KINDS:
            raise ValueError(f"kind must be one of {', '.join(_SINK_KINDS)}, got {self.kind!r}")
        if self.kind == "save" and not self.path:
            raise ValueError("path must be a file name for a 'save' sink")
        if self.grpc_port is not None and not (isinstance(self.grpc_port, int) and 0 < self.grpc_port < 65536):
            raise ValueError(f"grpc_port must be an integer in 1..65535, got {self.grpc_port!r}")

    @staticmethod
    def save(path) -> "RerunSink":
        return RerunSink("save", path=str(path))

    @staticmethod
    def spawn() -> "RerunSink":
        return RerunSink("spawn")

    @staticmethod
    def serve(grpc_port: int | None = None, web_viewer: bool = True) -> "RerunSink":
        return RerunSink("serve", grpc_port=grpc_port, web_viewer=web_viewer)

    def attach(self, recording: rr.RecordingStream, blueprint=None) -> str | None:
        """Connect ``recording`` to this sink; returns the server URI of a "serve" sink."""
        if self.kind == "save":
            recording.save(self.path, default_blueprint=blueprint)
            return None
        if self.kind == "spawn":
            recording.spawn(default_blueprint=blueprint)
            return None
        uri = recording.serve_grpc(grpc_port=self.grpc_port, default_blueprint=blueprint)
        if self.web_viewer:
            rr.serve_web_viewer(connect_to=uri, open_browser=False)
        return uri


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
                    rrb.TimeSeriesView(origin="stats", contents="stats/iterations", name="Newton iterations"),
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


class RerunLogger:
    """Logs solutions and paths of one robot to its own Rerun recording stream."""

    def __init__(
        self,
        robot: Robot,
        sink: RerunSink | None = None,
        *,
        application_id: str = "ctr_casadi",
        recording_id: str | None = None,
        force_scale: float = 0.1,
        send_blueprint: bool = True,
    ):
        """``sink`` None keeps the data in the stream's buffer (attach a sink later with
        ``attach``); ``force_scale`` is the arrow length per newton [m/N]."""
        if not isinstance(robot, Robot):
            raise ValueError(f"robot must be a ctr_casadi.Robot, got {type(robot).__name__}")
        if not (math.isfinite(force_scale) and force_scale > 0):
            raise ValueError(f"force_scale must be a positive finite number [m/N], got {force_scale!r}")
        self.robot = robot
        self.force_scale = float(force_scale)
        self.blueprint = default_blueprint(robot) if send_blueprint else None
        self.recording = rr.RecordingStream(application_id, recording_id=recording_id or str(uuid.uuid4()))
        self.server_uri: str | None = None
        self._trail: list[np.ndarray] = []
        self._snap_points: list[np.ndarray] = []
        if sink is not None:
            self.attach(sink)

    def attach(self, sink: RerunSink) -> str | None:
        """Send the recording (and the default blueprint) to ``sink``."""
        self.server_uri = sink.attach(self.recording, self.blueprint)
        return self.server_uri

    # --- one solution -------------------------------------------------------------------
    def log_solution(
        self,
        solution: Solution,
        *,
        step: int | None = None,
        path_s: float | None = None,
        stability_margin: float | None = None,
    ) -> None:
        """Log the shape, loads, tip frame and scalars of one solution (at ``step``/``path_s`` if given)."""
        if not isinstance(solution, Solution):
            raise ValueError(f"solution must be a ctr_casadi.Solution, got {type(solution).__name__}")
        if solution.actuation is None:
            raise ValueError("solution.actuation must be set (solutions from model.solve carry it)")
        rec = self.recording
        if step is not None:
            rec.set_time("step", sequence=int(step))
        if path_s is not None:
            rec.set_time("path_s", duration=float(path_s))
        tips = solution.actuation.tip_arc_lengths(self.robot)
        s = solution.arc_length
        for i, tube in enumerate(self.robot.tubes):
            inside = s <= tips[i] + 1e-12
            points = solution.backbone[inside]
            if s[inside][-1] < tips[i] - 1e-12:  # the tip fell between stored points
                points = np.vstack([points, _point_at(solution, tips[i])])
            rec.log(
                f"robot/tube_{i}",
                rr.LineStrips3D([points], radii=tube.outer_diameter / 2.0, colors=[tube_color(i)]),
            )
        self._log_transitions(solution, tips)
        self._log_corners(solution)
        self._log_loads(solution, tips)
        rec.log("robot/tip", rr.Transform3D(translation=solution.tip_position, mat3x3=solution.tip_rotation))
        rec.log("robot/tip", rr.TransformAxes3D(axis_length=0.01))
        self._log_scalars(solution, tips, stability_margin)

    def _log_transitions(self, solution, tips) -> None:
        points, labels = [], []
        for i, (tube, beta) in enumerate(zip(self.robot.tubes, solution.actuation.beta)):
            points.append(_point_at(solution, tips[i]))
            labels.append(f"tip {i}")
            start_of_curve = tube.straight_length - beta
            if tube.curved_length > 0 and 0.0 < start_of_curve < tips[i]:
                points.append(_point_at(solution, start_of_curve))
                labels.append(f"curve {i}")
        self.recording.log("robot/transitions", rr.Points3D(points, radii=0.0006, labels=labels, colors=[(40, 40, 40)]))

    def _log_corners(self, solution) -> None:
        for key, value in solution.extras.items():
            if "corner" not in key:
                continue
            corners = np.asarray(value, dtype=float)
            if corners.ndim == 2 and corners.shape[0] == 3 and corners.shape[1] != 3:
                corners = corners.T
            if corners.ndim == 2 and corners.shape[1] == 3:
                self.recording.log("robot/corners", rr.Points3D(corners, radii=0.0005, colors=[(20, 20, 20)]))
                return

    def _log_loads(self, solution, tips) -> None:
        loads = solution.loads
        rec = self.recording
        if loads is None:
            return
        for i, force in loads.tip_forces.items():
            self._arrow(f"robot/loads/tip_force_{i}", _point_at(solution, tips[i]), force)
        for k, (s, force) in enumerate(loads.point_forces):
            self._arrow(f"robot/loads/point_force_{k}", _point_at(solution, s), force)
        samples = np.linspace(0.0, tips[0], 6)[1:]
        if loads.distributed_force is not None:
            per_length = np.asarray(loads.distributed_force)
            origins = np.array([_point_at(solution, s) for s in samples])
            rec.log(
                "robot/loads/distributed_force",
                rr.Arrows3D(origins=origins, vectors=np.tile(per_length * self.force_scale * 0.01, (len(samples), 1)),
                            labels=[f"{np.linalg.norm(per_length):.3g} N/m"] + [""] * (len(samples) - 1),
                            colors=[(200, 0, 200)]),
            )
        if loads.gravity is not None:
            g = np.asarray(loads.gravity)
            rec.log(
                "robot/loads/gravity",
                rr.Arrows3D(origins=[_point_at(solution, tips[0] / 2)], vectors=[g / max(np.linalg.norm(g), 1e-12) * 0.01],
                            labels=[f"g = {np.linalg.norm(g):.3g} m/s^2"], colors=[(120, 120, 120)]),
            )

    def _arrow(self, entity, origin, force) -> None:
        force = np.asarray(force, dtype=float)
        self.recording.log(
            entity,
            rr.Arrows3D(origins=[origin], vectors=[force * self.force_scale],
                        labels=[f"{np.linalg.norm(force):.3g} N"], colors=[(200, 0, 0)]),
        )

    def _log_scalars(self, solution, tips, stability_margin) -> None:
        rec = self.recording
        rec.log("stats/residual_norm", rr.Scalars(float(solution.residual_norm)))
        rec.log("stats/iterations", rr.Scalars(float(solution.iterations)))
        rec.log("stats/solve_time_s", rr.Scalars(float(solution.solve_time_s)))
        if stability_margin is not None and math.isfinite(stability_margin):
            rec.log("stats/stability_margin", rr.Scalars(float(stability_margin)))
        for axis, value in zip("xyz", solution.tip_position):
            rec.log(f"tip/{axis}", rr.Scalars(float(value)))
        for i in range(self.robot.n_tubes):
            proximal = float(solution.torsion[0, i])
            distal = float(np.interp(tips[i], solution.arc_length, solution.torsion[:, i]))
            rec.log(f"torsion/proximal/tube_{i}", rr.Scalars(proximal))
            rec.log(f"torsion/distal/tube_{i}", rr.Scalars(distal))

    # --- sequences ----------------------------------------------------------------------
    def log_step(self, step) -> None:
        """Log one ``ctr_casadi.paths.PathStep`` on the ``step`` and ``path_s`` timelines."""
        margin = step.stability_margin if math.isfinite(step.stability_margin) else None
        self.log_solution(step.solution, step=step.index, path_s=step.path_s, stability_margin=margin)
        self._trail.append(step.solution.tip_position)
        self.recording.log("robot/tip_trajectory", rr.LineStrips3D([np.array(self._trail)], radii=0.0002,
                                                                     colors=[(90, 90, 90)]))
        self.recording.log("stats/snap", rr.Scalars(1.0 if step.snap else 0.0))
        if step.snap:
            self._snap_points.append(step.solution.tip_position)
            self.recording.log("robot/snaps", rr.Points3D(self._snap_points, radii=0.0015, colors=[(255, 0, 0)]))

    def log_path(self, result) -> None:
        """Log every step of a ``ctr_casadi.paths.PathResult``."""
        for step in result.steps:
            self.log_step(step)

    def log_sequence(self, solutions, path_s=None, stability_margins=None) -> None:
        """Log plain solutions as steps 0, 1, ... (``path_s``/``stability_margins``: one per solution)."""
        solutions = list(solutions)
        for name, values in (("path_s", path_s), ("stability_margins", stability_margins)):
            if values is not None and len(values) != len(solutions):
                raise ValueError(f"{name} must have one value per solution ({len(solutions)}), got {len(values)}")
        for k, solution in enumerate(solutions):
            self.log_solution(
                solution, step=k,
                path_s=None if path_s is None else path_s[k],
                stability_margin=None if stability_margins is None else stability_margins[k],
            )

    def flush(self) -> None:
        self.recording.flush()

    def close(self) -> None:
        """Flush and disconnect (finishes an .rrd file)."""
        self.recording.flush()
        self.recording.disconnect()

    def __enter__(self) -> "RerunLogger":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def wait_for_viewer(uri: str | None, stream=None) -> None:
    """Keep a served recording alive until Ctrl-C (the server lives in this process)."""
    import time

    stream = sys.stderr if stream is None else stream
    stream.write(f"serving Rerun recording at {uri}; press Ctrl-C to stop\n")
    stream.flush()
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
