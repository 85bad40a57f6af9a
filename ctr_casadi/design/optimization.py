"""``optimize``: a design problem solved end to end -- starts, the NLP (and its stability solves),
the independent verification -- as one library call returning a ``DesignResult``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..description.loads import Loads
from ..description.robot import Robot
from .corridor import Corridor
from .problem import DesignProblem
from .settings import DesignSettings
from .verification import cosserat_model, reached, verify


@dataclass(frozen=True)
class DesignResult:
    """An optimized design, its actuation per target and its verification."""

    robot: Robot
    """The optimized robot (the start robot with the free fields changed; names kept)."""
    start_robot: Robot
    """The robot the optimization started from."""
    parameters: tuple[str, ...]
    """Names of the free design variables, "field[tube]"."""
    units: tuple[str, ...]
    """Units of ``design`` per variable ("1/m", "mm")."""
    design: np.ndarray
    """The free design variables at the optimum (``units``)."""
    design_start: np.ndarray
    """The free design variables of the start robot."""
    targets: np.ndarray
    """(K, 3) targets [m]."""
    actuations: np.ndarray
    """(K, 2 n) actuation q = [alpha (rad), beta (m)] per target."""
    tips: np.ndarray
    """(K, 3) the NLP's tips [m]."""
    verification: tuple[dict, ...]
    """One row per target (``verification.verify``: cold PCS and Cosserat errors, margins, ...)."""
    return_status: str
    """IPOPT's status of the last solve, as IPOPT reports it."""
    stop_reason: str
    """"reached" (the stopping rule stopped IPOPT) or "ipopt" (IPOPT's own test or limit)."""
    iterations: int
    """IPOPT iterations over every solve (first and stability solves)."""
    stability_margins: np.ndarray
    """(K,) smallest singular value of the shooting Jacobian per target at the optimum."""
    stability_targets: tuple[int, ...]
    """Targets that needed the stability row."""
    reach_tolerance: float
    """[m] The verification counts a target as reached within this."""
    details: dict = field(default_factory=dict, repr=False)
    """The NLP's full result dict (times, history, statuses, unknowns)."""

    @property
    def verified(self) -> bool:
        """Every target reached by its cold PCS solve (and its Cosserat solve converged, and the
        backbone in the corridor if there is one)."""
        return all(reached(row, self.reach_tolerance) for row in self.verification)

    @property
    def verified_errors(self) -> np.ndarray:
        """(K,) cold PCS tip errors [m]."""
        return 1e-3 * np.array([row["pcs_tip_error_mm"] for row in self.verification])

    def table(self) -> list[dict]:
        """The verification rows without the solutions (plain numbers)."""
        return [{k: v for k, v in row.items() if not k.startswith("_")} for row in self.verification]


def _designed(problem: DesignProblem, design) -> Robot:
    """The optimized robot, named and annotated as a design of the start robot."""
    start = problem.robot
    free = ", ".join(problem.space.label(j) for j in range(problem.space.size))
    note = f"Designed by ctr_casadi.design.optimize from the robot {start.name or '(unnamed)'}: {free} changed."
    return replace(problem.robot_of(design), name=f"{start.name}_design" if start.name else "design",
                   notes=f"{note}\n{start.notes}" if start.notes else note)


def result_of(problem: DesignProblem, result: dict, rows: list[dict]) -> DesignResult:
    space = problem.space
    actuations = np.array([problem.actuation_of(a).q for a in result["actuation_variables"]])
    return DesignResult(
        robot=_designed(problem, result["design"]), start_robot=problem.robot,
        parameters=tuple(space.label(j) for j in range(space.size)),
        units=tuple(space.unit_name(j) for j in range(space.size)),
        design=np.asarray(result["design"], dtype=float), design_start=space.start.copy(),
        targets=problem.targets.copy(), actuations=actuations, tips=np.asarray(result["tips"]),
        verification=tuple(rows), return_status=result["return_status"], stop_reason=result["stop_reason"],
        iterations=int(result.get("iterations_total", result["iterations"])),
        stability_margins=np.asarray(result["stability_margins"]),
        stability_targets=tuple(result.get("stability_targets", ())),
        reach_tolerance=problem.settings.reach_tolerance, details=result)


def optimize(robot: Robot, targets, free=("precurvature", "curved_length"),
             settings: DesignSettings = DesignSettings(), loads: Loads | None = None,
             corridor: Corridor | None = None, bounds=None) -> DesignResult:
    """Design ``robot``'s free parameters (``parameters.FREE_PARAMETERS`` names, "name" for every
    tube or "name[i]"; SI ``bounds`` per name) so that it reaches every target ((K, 3) [m]) under
    ``loads``, each target with its own actuation, with every margin above the stability floor
    (and the backbone inside ``corridor``); then verify every target by cold PCS and Cosserat
    solves. The start is the robot's design and, per target, the closest of
    ``settings.initial_samples`` random actuations of it."""
    problem = DesignProblem(robot, targets, free, settings, loads, corridor, bounds)
    actuation_start, unknowns_start = problem.initial_guess()
    result = problem.optimize(problem.space.start, actuation_start, unknowns_start, free_design=True,
                              label="IPOPT, design free")
    rows = verify(problem, result, cosserat_model(problem))
    return result_of(problem, result, rows)
