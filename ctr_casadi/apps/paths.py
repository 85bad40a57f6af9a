"""Following actuator paths: solve a sequence of actuations with warm starts, watch the stability
indicator, and flag snaps (the paper's Table 6 paths are ``description.presets.table6_path``).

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
"""

from __future__ import annotations

import csv
import math
import sys
import warnings
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from tqdm import tqdm

from ..description.loads import Loads
from ..description.robot import (PLAUSIBLE_LENGTH, PLAUSIBLE_ROTATION, Actuation, ImplausibleValueWarning, Robot,
                                 implausible_actuation, validate_actuations)
from ..description.validation import count, flag, positive, setting, validate_fields
from ..models.solution import Solution
from ..numerics.status import SolveStatus

#: ``follow_path`` shows a progress bar for paths longer than this (unless told otherwise).
PROGRESS_MIN_STEPS = 100

# --- following a path ---------------------------------------------------------------------
@dataclass(frozen=True)
class PathSettings:
    """How ``follow_path`` warm-starts and detects snaps."""

    warm_start: bool = setting(True, flag())
    """Start each solve from the previous converged solution's unknowns (else the model's cold guess)."""
    jump_threshold: float = setting(0.5, positive())
    """Smallest max-abs change of the unknowns [1/m] between two steps that can count as a jump."""
    jump_factor: float = setting(10.0, positive())
    """A jump's rate of change per path length must exceed this many times the recent median rate."""
    jump_window: int = setting(10, count(1))
    """Number of previous steps whose median rate of change is the reference of ``jump_factor``."""
    rotation_length: float = setting(0.01, positive())
    """rho [m/rad] of the path-length metric ds^2 = sum(d beta^2 + (rho d alpha)^2)."""
    stability: bool = setting(True, flag())
    """Evaluate the shooting Jacobian (stability margin, det sign) at every step."""

    def __post_init__(self):
        validate_fields(self)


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
        """One row per step: actuation, tip, solver statistics, torsions, stability, snap flags.

        This is a *result* file, not a path to follow: its columns are ``step, path_s,
        alpha_0 .. alpha_{n-1}, beta_0 .. beta_{n-1}`` (0-based, the Python tube index) and then
        the tip and solver columns. The *input* of ``ctr-casadi path --actuations`` has only the
        columns ``alpha_1 .. alpha_n, beta_1 .. beta_n`` (1-based, the paper's numbering;
        ``apps.actuation_files``), which tells the two apart and names this one if it is given."""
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


def warn_implausible_rows(Q: np.ndarray, n: int, where: Callable[[int], str]) -> None:
    """One ``ImplausibleValueWarning`` for the rows of a (K, 2n) array [alpha | beta] whose values
    suggest the wrong unit (``implausible_actuation``): it names the first such row by
    ``where(k)`` and counts the others."""
    with np.errstate(invalid="ignore"):
        odd = (np.abs(Q[:, :n]) > PLAUSIBLE_ROTATION).any(axis=1) | (np.abs(Q[:, n:]) > PLAUSIBLE_LENGTH).any(axis=1)
    rows = np.flatnonzero(odd)
    if rows.size:
        k = int(rows[0])
        more = f" (and {rows.size - 1} more rows)" if rows.size > 1 else ""
        message = "; ".join(implausible_actuation(tuple(Q[k, :n]), tuple(Q[k, n:])))
        warnings.warn(f"{where(k)}: {message}{more}", ImplausibleValueWarning, stacklevel=3)


def step_actuations(actuations, robot: Robot | None) -> list[Actuation]:
    """The steps of a path as validated ``Actuation``s: a sequence of ``Actuation`` or a (K, 2n)
    array [alpha | beta] (one row per step). Every error names its step, ``actuations[k]: ...``;
    the rows of an array whose values suggest the wrong unit give one warning."""
    items = actuations if isinstance(actuations, np.ndarray) else list(actuations)
    if len(items) == 0:
        raise ValueError("actuations must contain at least one Actuation (or one row [alpha | beta])")
    if isinstance(items, np.ndarray) or not any(isinstance(a, Actuation) for a in items):
        if robot is None:
            raise ValueError("actuations as a (K, 2n) array need a model with a robot (model.robot)")
        Q = validate_actuations(items, robot, "actuations")
        warn_implausible_rows(Q, robot.n_tubes, lambda k: f"actuations[{k}]")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ImplausibleValueWarning)  # warned once above
            return [Actuation.from_q(q) for q in Q]
    for k, actuation in enumerate(items):
        if not isinstance(actuation, Actuation):
            raise ValueError(f"actuations[{k}] must be a ctr_casadi.Actuation, got {type(actuation).__name__}")
        if robot is not None:
            try:
                actuation.validate_for(robot)
            except ValueError as error:
                raise ValueError(f"actuations[{k}]: {error}") from None
    return items


def _step_loads(loads, actuations: list[Actuation], robot: Robot | None) -> list:
    """One ``Loads`` (or None) per step, each checked against its step's actuation."""
    if loads is None or isinstance(loads, Loads):
        step_loads = [loads] * len(actuations)
    else:
        step_loads = list(loads)
        if len(step_loads) != len(actuations):
            raise ValueError(
                f"loads must be one Loads or one per actuation ({len(actuations)}), got {len(step_loads)}"
            )
    for k, (load, actuation) in enumerate(zip(step_loads, actuations)):
        if load is not None and not isinstance(load, Loads):
            raise ValueError(f"loads[{k}] must be a ctr_casadi.Loads or None, got {type(load).__name__}")
        if load is not None and robot is not None:
            try:
                load.validate_for(robot, actuation)
            except ValueError as error:
                label = "loads" if isinstance(loads, Loads) else f"loads[{k}]"
                raise ValueError(f"actuations[{k}]: {label}: {error}") from None
    return step_loads


def follow_path(
    model,
    actuations: Sequence[Actuation],
    loads: Loads | Sequence[Loads] | None = None,
    *,
    settings: PathSettings | None = None,
    guess=None,
    on_step: Callable[[PathStep, int], None] | None = None,
    progress: bool | None = None,
) -> PathResult:
    """Solve ``model`` along ``actuations``, warm-starting each step from the previous one.

    ``actuations`` is a sequence of ``Actuation`` or a (K, 2n) array [alpha | beta], one row per
    step; every step (and its loads) is validated before the first solve, and an error names its
    step (``actuations[6]: beta must be ...``). ``loads`` is one ``Loads`` for every step, a sequence with one per step, or None (unloaded).
    ``guess`` seeds the first step. ``on_step(step, total)`` is called after each step (progress
    bars, live Rerun streaming). Steps that do not converge are kept and reported as such
    (``PathResult.converged``); the next step then warm-starts from the last converged one.
    ``progress``: a tqdm bar on stderr (None: only for paths over ``PROGRESS_MIN_STEPS`` steps).
    """
    settings = settings or PathSettings()
    robot = getattr(model, "robot", None)
    actuations = step_actuations(actuations, robot)
    step_loads = _step_loads(loads, actuations, robot)
    s = path_lengths(actuations, settings.rotation_length)
    result = PathResult(model=getattr(model, "name", type(model).__name__), robot=getattr(model, "robot", None))
    previous: PathStep | None = None
    warm = guess
    rates: list[float] = []
    show = len(actuations) > PROGRESS_MIN_STEPS if progress is None else bool(progress)
    bar = tqdm(total=len(actuations), desc=f"path ({result.model})", unit="step", file=sys.stderr, disable=not show)
    for k, (actuation, load) in enumerate(zip(actuations, step_loads)):
        use_warm = warm is not None and (settings.warm_start or k == 0)
        solution = model.solve(actuation, load, guess=warm if use_warm else None)
        # An UNSTABLE solution is a root too: its margin and sign are what shows the snap.
        root = solution.status in (SolveStatus.CONVERGED, SolveStatus.UNSTABLE)
        margin, sign = model.stability(solution) if settings.stability and root else (float("nan"), 0)
        step = PathStep(index=k, path_s=float(s[k]), solution=solution, stability_margin=margin,
                        jacobian_det_sign=sign, warm_started=bool(use_warm))
        if previous is not None and root:
            jump = float(np.max(np.abs(solution.unknowns - previous.solution.unknowns))) if solution.unknowns.size else 0.0
            step.unknowns_jump = jump
            ds = float(s[k] - previous.path_s)
            rate = jump / ds if ds > 0 else float("inf")
            reasons = []
            if sign and previous.jacobian_det_sign and sign != previous.jacobian_det_sign:
                reasons.append("det-sign-flip")
            recent = [r for r in rates[-settings.jump_window :] if math.isfinite(r)]  # floats: math is 10x faster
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
        bar.update(1)
        if on_step is not None:
            on_step(step, len(actuations))
    bar.close()
    return result
