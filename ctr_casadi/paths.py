"""Following actuator paths: solve a sequence of actuations with warm starts, watch the stability
indicator, and flag snaps. Also the paper's Table 6 paths and the ``path`` CLI subcommand.

Snap detection
--------------
At every step the exact shooting Jacobian J = d residual / d unknowns (the model graph's own
Jacobian, ``ShapeModel.shooting_jacobian_function``) is evaluated at the solution. Its smallest
singular value is the stability indicator: it goes to zero at a fold (the end of a stable branch).
A step is flagged as a snap when

- ``"det-sign-flip"``: sign(det J) differs from the previous converged step (the solve crossed a
  fold onto another branch), or
- ``"unknowns-jump"``: the unknowns moved by more than ``PathSettings.jump_threshold`` (max-abs,
  1/m) AND their rate of change per path length is more than ``PathSettings.jump_factor`` times
  the median rate over the previous ``PathSettings.jump_window`` steps, i.e. the solution jumped
  while the actuation moved little.

Path length
-----------
``path_s`` is the arc length of the path in actuator space with the metric
ds^2 = sum_i (d beta_i^2 + (rho d alpha_i)^2), rho = ``PathSettings.rotation_length`` [m/rad]
(a rotation is counted as the travel of a point at distance rho from the tube axis). It is known
before solving and is the ``path_s`` timeline of the Rerun log.

Table 6 conversion (paper -> this project)
------------------------------------------
The paper (Pourafzal et al., Sec. 3.3, Table 6) gives for paths 1..4 the end translations D_1e,
D_2e [mm], the per-sample increments dD_1, dD_2 [mm], the end rotations alpha_1E, alpha_2E [deg]
and the per-sample increments d alpha_1, d alpha_2 [deg], all from the common start
q_aI = (alpha_1, alpha_2, beta_1, beta_2) = (0, 0, 0.195 m, 0.115 m).

- D_i is the base position beta_i of this project (the start 195/115 mm equals q_aI's beta, and
  the stated ranges beta_1 in [165, 225] mm, beta_2 in [105, 135] mm contain every D_e).
- The translation increments carry the opposite sign: in all four paths dD_i > 0 exactly when
  D_i decreases towards D_ie (e.g. path 1: D_1 195 -> 165 with dD_1 = +0.2; path 3: D_2 115 -> 130
  with dD_2 = -0.3). So dD_i is the *insertion* increment and beta_i(k+1) = beta_i(k) - dD_i.
- Rotations keep their sign (d alpha_i has the sign of alpha_iE - 0 in every path); degrees -> rad.
- The increments of the four actuators imply different numbers of samples (path 1: 150, 25, 360,
  300). We read "sampled at rate dq_a" as: every actuator moves by its own increment per sample
  and stops when it reaches its end value; the path has max_i ceil(|end_i - start_i| / |d_i|)
  samples after the start, and the last sample is exactly the end point.

Inconsistencies found in the paper's numbers (reported, not "fixed"):
- The paper says the outer tube's outward length at q_aI is 0.04 m, but Table 5 gives
  L_2 = 105 + 65 = 170 mm, so l_2 = 170 - 115 = 55 mm. (0.04 m would match Table 2's curved
  length 50 mm of tube 2.) The inner tube's 0.095 m = 290 - 195 mm is consistent. We use Table 5.
- Path 4 ends at alpha_1E = -270 deg, outside the stated range alpha_i in [-pi, pi]; it is kept
  as given (the base rotation is unbounded physically; -270 deg is the same pose as +90 deg).
- Path 3's dD_1 = 0.6 mm does not divide |175 - 195| = 20 mm (33.3 samples) and path 3/4's rotation
  increments 0.8 deg do not divide 90 / 270 deg (112.5 / 337.5 samples): the last increment of
  those actuators is partial.
- Table 5's row "Shear Modulus (J)" is G (26.3 GPa).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from .loads import Loads
from .robot import Actuation, Robot
from .solution import Solution

#: The common start q_aI of the paper's Table 6 paths.
TABLE6_START = Actuation(alpha=(0.0, 0.0), beta=(0.195, 0.115))

#: Table 6 as printed: path -> (D_1e, D_2e, dD_1, dD_2 [mm], alpha_1E, alpha_2E, d alpha_1, d alpha_2 [deg]).
TABLE6 = {
    1: (165.0, 110.0, 0.2, 0.2, 180.0, 45.0, 0.5, 0.15),
    2: (165.0, 105.0, 0.2, 0.1, 180.0, 0.0, 0.5, 0.0),
    3: (175.0, 130.0, 0.6, -0.3, 90.0, -90.0, 0.8, -0.8),
    4: (175.0, 130.0, 0.08, -0.1, -270.0, 90.0, -0.8, 0.4),
}


def table6_actuations(k: int, stride: int = 1) -> list[Actuation]:
    """Table 6 path ``k`` (1..4) converted to this project's conventions (module docstring).

    Returns the start q_aI followed by every sample up to the end point; ``stride`` keeps every
    stride-th sample (the start and the end are always kept).
    """
    if isinstance(k, bool) or int(k) != k or k not in TABLE6:
        raise ValueError(f"Table 6 path must be one of 1, 2, 3, 4, got {k!r}")
    if isinstance(stride, bool) or int(stride) != stride or stride < 1:
        raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
    d1e, d2e, dd1, dd2, a1e, a2e, da1, da2 = TABLE6[int(k)]
    start = TABLE6_START.q
    end = np.array([math.radians(a1e), math.radians(a2e), d1e * 1e-3, d2e * 1e-3])
    # Per-sample increments in q = [alpha_1, alpha_2, beta_1, beta_2]; dD is an insertion step.
    increment = np.array([math.radians(da1), math.radians(da2), -dd1 * 1e-3, -dd2 * 1e-3])
    delta = end - start
    samples = 0
    for j in range(4):
        if delta[j] == 0.0:
            continue
        if increment[j] == 0.0 or np.sign(increment[j]) != np.sign(delta[j]):
            raise ValueError(f"Table 6 path {k}: increment {j} does not move towards its end value")
        # round() guards against 30 / 0.2 = 149.99999999999997 in floating point
        ratio = abs(delta[j] / increment[j])
        samples = max(samples, math.ceil(round(ratio, 9)))
    qs = []
    for n in range(samples + 1):
        q = start + n * increment
        # each actuator stops at its end value (the documented reading of Table 6)
        q = np.where(delta >= 0, np.minimum(q, end), np.maximum(q, end))
        q = np.where(delta == 0, start, q)
        qs.append(q)
    keep = list(range(0, samples + 1, int(stride)))
    if keep[-1] != samples:
        keep.append(samples)
    return [Actuation.from_q(qs[n]) for n in keep]


# --- following a path ---------------------------------------------------------------------
@dataclass(frozen=True)
class PathSettings:
    """How ``follow_path`` warm-starts and detects snaps."""

    warm_start: bool = True
    """Start each solve from the previous converged solution's unknowns (else the model's cold guess)."""
    jump_threshold: float = 0.5
    """Smallest max-abs change of the unknowns [1/m] between two steps that can count as a jump."""
    jump_factor: float = 10.0
    """A jump's rate of change per path length must exceed this many times the recent median rate."""
    jump_window: int = 10
    """Number of previous steps whose median rate of change is the reference of ``jump_factor``."""
    rotation_length: float = 0.01
    """rho [m/rad] of the path-length metric ds^2 = sum(d beta^2 + (rho d alpha)^2)."""
    stability: bool = True
    """Evaluate the shooting Jacobian (stability margin, det sign) at every step."""

    def __post_init__(self):
        for name in ("jump_threshold", "jump_factor", "rotation_length"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if isinstance(self.jump_window, bool) or int(self.jump_window) != self.jump_window or self.jump_window < 1:
            raise ValueError(f"jump_window must be an integer >= 1, got {self.jump_window!r}")


@dataclass
class PathStep:
    """One solved step of a path."""

    index: int
    """Step number, 0 first."""
    path_s: float
    """Arc length along the path in actuator space up to this step (module docstring)."""
    solution: Solution
    """The solve of this step."""
    stability_margin: float = float("nan")
    """Smallest singular value of the shooting Jacobian (nan if not evaluated)."""
    jacobian_det_sign: int = 0
    """Sign of det(shooting Jacobian): +1, -1, or 0 if not evaluated / singular."""
    unknowns_jump: float = 0.0
    """Max-abs change of the unknowns from the previous step [1/m]."""
    warm_started: bool = False
    """Whether the solve started from the previous step's unknowns."""
    snap_reasons: tuple[str, ...] = ()
    """Why this step was flagged as a snap ("det-sign-flip", "unknowns-jump"); empty if not."""

    @property
    def snap(self) -> bool:
        return bool(self.snap_reasons)


@dataclass
class PathResult:
    """The steps of a followed path and their statistics (arrays are per step)."""

    steps: list[PathStep] = field(default_factory=list)
    model: str = ""
    """Name of the model that solved the path."""
    robot: Robot | None = None
    """The robot the path was solved for (used to read each tube's distal torsion at its tip)."""

    def __len__(self) -> int:
        return len(self.steps)

    @property
    def solutions(self) -> list[Solution]:
        return [step.solution for step in self.steps]

    @property
    def converged(self) -> bool:
        """True if every step converged."""
        return all(step.solution.converged for step in self.steps)

    @property
    def snaps(self) -> list[int]:
        """Indices of the steps flagged as snaps."""
        return [step.index for step in self.steps if step.snap]

    @property
    def path_s(self) -> np.ndarray:
        return np.array([step.path_s for step in self.steps])

    @property
    def tip_positions(self) -> np.ndarray:
        return np.array([step.solution.tip_position for step in self.steps]).reshape(-1, 3)

    @property
    def iterations(self) -> np.ndarray:
        return np.array([step.solution.iterations for step in self.steps], dtype=int)

    @property
    def residual_norms(self) -> np.ndarray:
        return np.array([step.solution.residual_norm for step in self.steps])

    @property
    def solve_times(self) -> np.ndarray:
        return np.array([step.solution.solve_time_s for step in self.steps])

    @property
    def stability_margins(self) -> np.ndarray:
        return np.array([step.stability_margin for step in self.steps])

    @property
    def actuations(self) -> np.ndarray:
        return np.array([step.solution.actuation.q for step in self.steps])

    def write_csv(self, path) -> None:
        """One row per step: actuation, tip, solver statistics, torsions, stability, snap flags."""
        if not self.steps:
            raise ValueError("cannot write an empty path result")
        n = self.steps[0].solution.twist_angle.shape[1]
        header = ["step", "path_s"] + [f"alpha_{i}" for i in range(n)] + [f"beta_{i}" for i in range(n)]
        header += ["tip_x", "tip_y", "tip_z", "converged", "residual_norm", "iterations", "solve_time_s",
                   "strategy", "warm_started", "stability_margin", "jacobian_det_sign", "unknowns_jump",
                   "snap", "snap_reasons"]
        header += [f"tau_proximal_{i}" for i in range(n)] + [f"tau_distal_{i}" for i in range(n)]
        with open(path, "w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(header)
            for step in self.steps:
                sol = step.solution
                proximal, distal = tube_torsions(sol, self.robot)
                writer.writerow(
                    [step.index, _num(step.path_s), *map(_num, sol.actuation.q), *map(_num, sol.tip_position),
                     int(sol.converged), _num(sol.residual_norm), sol.iterations, _num(sol.solve_time_s),
                     sol.strategy, int(step.warm_started), _num(step.stability_margin), step.jacobian_det_sign,
                     _num(step.unknowns_jump), int(step.snap), ";".join(step.snap_reasons),
                     *map(_num, proximal), *map(_num, distal)]
                )


def _num(value) -> str:
    """A float as the shortest text that reads back to the same double."""
    return repr(float(value))


def tube_torsions(solution: Solution, robot: Robot | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(proximal, distal) torsion tau_i at s = 0 and at each tube's tip s = l_i [1/m]."""
    proximal = np.asarray(solution.torsion[0], dtype=float)
    if solution.actuation is not None and robot is not None:
        tips = solution.actuation.tip_arc_lengths(robot)
    else:
        # torsion is frozen past a tube's tip (Solution docstring), so the last point holds it
        return proximal, np.asarray(solution.torsion[-1], dtype=float)
    distal = np.array([np.interp(tips[i], solution.arc_length, solution.torsion[:, i]) for i in range(proximal.size)])
    return proximal, distal


def path_lengths(actuations: Sequence[Actuation], rotation_length: float) -> np.ndarray:
    """Cumulative actuator-space arc length of a sequence of actuations (module docstring)."""
    qs = np.array([a.q for a in actuations])
    n = qs.shape[1] // 2
    weights = np.concatenate([np.full(n, rotation_length), np.ones(n)])
    ds = np.linalg.norm(np.diff(qs, axis=0) * weights, axis=1)
    return np.concatenate([[0.0], np.cumsum(ds)])


def follow_path(
    model,
    actuations: Sequence[Actuation],
    loads: Loads | Sequence[Loads] | None = None,
    *,
    settings: PathSettings | None = None,
    guess=None,
    on_step: Callable[[PathStep, int], None] | None = None,
) -> PathResult:
    """Solve ``model`` along ``actuations``, warm-starting each step from the previous one.

    ``loads`` is one ``Loads`` for every step, a sequence with one per step, or None (unloaded).
    ``guess`` seeds the first step. ``on_step(step, total)`` is called after each step (progress
    bars, live Rerun streaming). Steps that do not converge are kept and reported as such
    (``PathResult.converged``); the next step then warm-starts from the last converged one.
    """
    settings = settings or PathSettings()
    actuations = list(actuations)
    if not actuations:
        raise ValueError("actuations must contain at least one Actuation")
    for k, actuation in enumerate(actuations):
        if not isinstance(actuation, Actuation):
            raise ValueError(f"actuations[{k}] must be a ctr_casadi.Actuation, got {type(actuation).__name__}")
    if loads is None or isinstance(loads, Loads):
        step_loads = [loads] * len(actuations)
    else:
        step_loads = list(loads)
        if len(step_loads) != len(actuations):
            raise ValueError(
                f"loads must be one Loads or one per actuation ({len(actuations)}), got {len(step_loads)}"
            )
    s = path_lengths(actuations, settings.rotation_length)
    result = PathResult(model=getattr(model, "name", type(model).__name__), robot=getattr(model, "robot", None))
    previous: PathStep | None = None
    warm = guess
    rates: list[float] = []
    for k, (actuation, load) in enumerate(zip(actuations, step_loads)):
        use_warm = warm is not None and (settings.warm_start or k == 0)
        solution = model.solve(actuation, load, guess=warm if use_warm else None)
        margin, sign = model.stability(solution) if settings.stability and solution.converged else (float("nan"), 0)
        step = PathStep(index=k, path_s=float(s[k]), solution=solution, stability_margin=margin,
                        jacobian_det_sign=sign, warm_started=bool(use_warm))
        if previous is not None and solution.converged:
            jump = float(np.max(np.abs(solution.unknowns - previous.solution.unknowns))) if solution.unknowns.size else 0.0
            step.unknowns_jump = jump
            ds = float(s[k] - previous.path_s)
            rate = jump / ds if ds > 0 else float("inf")
            reasons = []
            if sign and previous.jacobian_det_sign and sign != previous.jacobian_det_sign:
                reasons.append("det-sign-flip")
            recent = [r for r in rates[-settings.jump_window :] if np.isfinite(r)]
            # A jump is judged against the recent rate of change, so it needs a few reference
            # steps first (without them every first step's motion would look like a jump).
            if len(recent) >= min(3, settings.jump_window):
                if jump > settings.jump_threshold and rate > settings.jump_factor * float(np.median(recent)):
                    reasons.append("unknowns-jump")
            step.snap_reasons = tuple(reasons)
            rates.append(rate)
        result.steps.append(step)
        if solution.converged:
            previous = step
            warm = solution.unknowns
        if on_step is not None:
            on_step(step, len(actuations))
    return result


# --- command line -------------------------------------------------------------------------
class TextProgressBar:
    """A plain text progress bar on a stream (stderr by default), redrawn in place."""

    def __init__(self, total: int, stream=None, width: int = 30, label: str = "path"):
        self.total, self.width, self.label = int(total), int(width), label
        self.stream = sys.stderr if stream is None else stream
        self.start = time.perf_counter()

    def update(self, done: int, note: str = "") -> None:
        """Redraw (only when the shown percentage changes, a note appears, or at the end)."""
        percent = int(100 * done / max(self.total, 1))
        if percent == getattr(self, "_percent", None) and not note and done < self.total:
            return
        self._percent = percent
        filled = int(self.width * done / max(self.total, 1))
        elapsed = time.perf_counter() - self.start
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {done}/{self.total} {elapsed:6.1f} s {note}")
        if done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


#: Paths with more steps than this get a progress bar on stderr.
PROGRESS_MIN_STEPS = 20


def _preset_path(name: str, stride: int):
    if not name.startswith("table6-"):
        raise ValueError(f"--preset must be table6-1 .. table6-4, got {name!r}")
    try:
        k = int(name.split("-", 1)[1])
    except ValueError:
        raise ValueError(f"--preset must be table6-1 .. table6-4, got {name!r}") from None
    from . import presets

    return presets.table5(), table6_actuations(k, stride=stride)


def add_path_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``path`` subcommand to an argparse subparsers object; returns its parser."""
    from .cli import _add_load_arguments, add_model_arguments
    from .rerun_logging import add_rerun_arguments

    parser = subparsers.add_parser(
        "path",
        help="follow an actuator path (warm starts, snap detection)",
        description="Solve a sequence of actuations with warm starts and flag snaps.",
    )
    parser.add_argument("--preset", required=True, help="table6-1 .. table6-4 (the paper's Table 6 paths)")
    parser.add_argument("--stride", type=int, default=1, help="keep every stride-th sample of the path")
    add_model_arguments(parser)
    _add_load_arguments(parser)
    parser.add_argument("--cold", action="store_true", help="do not warm-start (every step from the cold guess)")
    parser.add_argument("--csv", help="write one row per step to this CSV file")
    parser.add_argument("--plot", help="write an overview figure (shapes, tip trajectory, solver statistics) to this PNG")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_rerun_arguments(parser)
    parser.set_defaults(run=run_path)
    return parser


def run_path(args) -> int:
    """Run the ``path`` subcommand; returns the exit code (0 only if every step converged)."""
    from .cli import PLOT_SUFFIXES, _loads_from, check_output_path, make_model
    from .rerun_logging import RerunLogger, sink_from_args, wait_for_viewer

    try:
        robot, actuations = _preset_path(args.preset, args.stride)
        loads = _loads_from(args)
        for actuation in actuations:
            loads.validate_for(robot, actuation)
        sink = sink_from_args(args)
        check_output_path("--plot", args.plot, PLOT_SUFFIXES)
        check_output_path("--csv", args.csv, (".csv",))
        check_output_path("--rerun", getattr(args, "rerun", None), (".rrd",))
        model = make_model(args, robot)
    except (ValueError, ImportError) as error:
        print(f"ctr-casadi: error: {error}", file=sys.stderr)
        return 2
    logger = RerunLogger(robot, sink) if sink is not None else None
    bar = None
    if not args.no_progress and len(actuations) > PROGRESS_MIN_STEPS:
        bar = TextProgressBar(len(actuations), label=args.preset)

    def on_step(step: PathStep, total: int) -> None:
        if logger is not None:
            logger.log_step(step)
        if bar is not None:
            bar.update(step.index + 1, "snap" if step.snap else "")

    result = follow_path(model, actuations, loads, settings=PathSettings(warm_start=not args.cold), on_step=on_step)
    if logger is not None:
        if sink.kind == "serve":
            wait_for_viewer(logger.server_uri)
        logger.close()
    if args.csv:
        result.write_csv(args.csv)
    if args.plot:
        from .figures import plot_path_overview, save_figure

        save_figure(plot_path_overview(result, robot), args.plot)
    failed = [step.index for step in result.steps if not step.solution.converged]
    print(
        f"{args.preset}: {len(result)} steps, model {result.model}, "
        f"{len(result) - len(failed)} converged, {int(result.iterations.sum())} Newton iterations, "
        f"snaps at steps {result.snaps if result.snaps else 'none'}"
    )
    if failed:
        print(f"ctr-casadi: error: {len(failed)} steps did not converge (first: {failed[0]})", file=sys.stderr)
        return 1
    return 0
