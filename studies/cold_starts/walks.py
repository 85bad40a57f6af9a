"""Random actuator walks under load: ``cc.follow_path`` (warm starts, snap detection) along a
random walk in actuator space, every ``check_every``-th step compared with a cold solve, which
follows the load from the unloaded robot at that actuation.

Each step must converge or be flagged (a snap, or a status other than converged). The walk may
legitimately sit on another equilibrium than the cold solve after a flagged snap (the robot's
shape depends on its path); what must not happen is a *silent* switch: a check that agreed with
the cold solve, then a later check that does not, with no step flagged between them.
"""

from __future__ import annotations

import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen.backend import using
from ctr_casadi.description.robot import invalid_actuations

from .checks import BRANCH_TOLERANCE, status_name
from .configurations import TABLE3_FORCE_MAGNITUDES, StudyRobot, random_actuations

#: Standard deviations of one walk step: rotation [rad] and insertion [m] of every tube.
ALPHA_STEP, BETA_STEP = 0.03, 3e-4


def walk_loads(n_tubes: int) -> cc.Loads:
    """Table 3's tip forces on the first ``n_tubes`` tubes, and gravity."""
    forces = {i: f for i, f in cc.presets.table3_loads().tip_forces.items() if i < n_tubes}
    assert len(forces) == n_tubes and TABLE3_FORCE_MAGNITUDES.size >= n_tubes
    return cc.Loads(tip_forces=forces, gravity=cc.DEFAULT_GRAVITY)


def random_walk(robot: StudyRobot, steps: int, rng: np.random.Generator) -> np.ndarray:
    """(steps, 2n) valid actuations: a random start, then Gaussian steps (``ALPHA_STEP``,
    ``BETA_STEP``); a step that breaks an actuation rule is redrawn (the walk stays put after 50)."""
    n = robot.robot.n_tubes
    scale = np.r_[np.full(n, ALPHA_STEP), np.full(n, BETA_STEP)]
    Q = np.empty((steps, 2 * n))
    Q[0] = random_actuations(robot, 1, rng)[0]
    for k in range(1, steps):
        Q[k] = Q[k - 1]
        for _ in range(50):
            trial = Q[k - 1] + scale * rng.normal(size=2 * n)
            if not invalid_actuations(trial[None, :], robot.robot)[0]:
                Q[k] = trial
                break
    return Q


def check_walk(model, robot: StudyRobot, steps: int, check_every: int, seed: int) -> dict:
    """Follow one random walk and compare it with cold solves (module docstring); one summary row."""
    rng = np.random.default_rng([seed, 7, robot.robot.n_tubes])
    actuations = [cc.Actuation.from_q(q) for q in random_walk(robot, steps, rng)]
    loads = walk_loads(robot.robot.n_tubes)
    with using("vm"):  # the walks are the Python solve's (warm steps, snap detection)
        result = cc.follow_path(model, actuations, loads, progress=False)
    flagged = [step.snap or status_name(step.solution) != "CONVERGED" for step in result.steps]
    agreed_at, silent, disagreements, cold_failed = None, [], 0, 0
    for k in range(0, steps, check_every):
        with using("vm"):
            cold = model.solve(actuations[k], loads)
        walk = result.steps[k].solution
        if not cold.converged:
            cold_failed += 1
            continue
        agree = walk.converged and np.linalg.norm(walk.tip_position - cold.tip_position) <= BRANCH_TOLERANCE
        disagreements += not agree
        if agree:
            agreed_at = k
        elif agreed_at is not None and walk.converged and not any(flagged[agreed_at + 1:k + 1]):
            silent.append(k)
            agreed_at = None
    converged = [step.solution.converged for step in result.steps]
    return {
        "robot": robot.label, "model": model.name, "steps": steps, "converged_steps": int(sum(converged)),
        "snap_steps": len(result.snaps), "flagged_steps": int(sum(flagged)),
        "failed_steps": int(sum(not c for c in converged)),
        "cold_checks": len(range(0, steps, check_every)), "cold_check_failed": cold_failed,
        "walk_differs_from_cold": disagreements, "silent_branch_switches": len(silent),
        "silent_switch_steps": " ".join(map(str, silent)),
        "total_newton_iterations": int(result.iterations.sum()),
    }
