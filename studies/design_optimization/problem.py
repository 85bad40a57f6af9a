"""The study's design problem: ``cc.design.DesignProblem`` on the paper's Table 2 robot with the
precurvatures and curved lengths free (each tube keeps its total length), the targets, load and
corridor of the study's ``DesignSettings``. The NLP, its kernels, the stopping rule and the starts
are the package's (``ctr_casadi/design/``); ``optimize_from`` is one start of the multi-start
sweep of ``studies/workspace_sweep``.
"""

from __future__ import annotations

import numpy as np

import ctr_casadi as cc
from ctr_casadi.design.problem import DesignProblem as PackageProblem

from .settings import DesignSettings

FREE = ("precurvature", "curved_length")


class DesignProblem(PackageProblem):
    """The Table 2 design problem of the study's settings."""

    def __init__(self, settings: DesignSettings = DesignSettings()):
        if not isinstance(settings, DesignSettings):
            raise ValueError(f"settings must be the study's DesignSettings, got {type(settings).__name__}")
        robot = cc.presets.table2()
        super().__init__(robot, settings.targets(), FREE, settings, settings.loads(), settings.corridor)
        self.base_robot = robot
        self.table2_design = self.space.start
        self.total_lengths = np.array([t.length for t in robot.tubes])
        self.outer_diameters = np.array([t.outer_diameter for t in robot.tubes])

    @staticmethod
    def table2_design_static() -> np.ndarray:
        """d = [kappa_i (1/m), Lc_i (mm)] of the Table 2 robot, without building a model."""
        return design_of(cc.presets.table2())


def design_of(robot: cc.Robot) -> np.ndarray:
    """d = [kappa_i (1/m), Lc_i (mm)] of a robot."""
    return np.concatenate([[t.precurvature for t in robot.tubes], [1e3 * t.curved_length for t in robot.tubes]])


def optimize_from(start_design, settings: DesignSettings = DesignSettings(), problem: DesignProblem | None = None) -> dict:
    """One start of a multi-start design sweep: initial actuations from the Table 2 samples,
    then the free-design NLP from ``start_design``. Every start (in this process, a process pool
    or a Dask worker) loads the same compiled kernels from the build cache: the targets, the load
    and the starting point are NLP parameters and inputs, not part of the build. Returns plain
    numbers (picklable for Dask)."""
    problem = problem or DesignProblem(settings)
    actuation_start, unknowns_start = problem.initial_guess()
    result = problem.optimize(np.asarray(start_design, dtype=float), actuation_start, unknowns_start, free_design=True)
    return {
        "start_design": np.asarray(start_design, dtype=float),
        "design": result["design"],
        "objective": result["objective"],
        "iterations": result["iterations_total"],
        "success": result["success"] or result["stop_reason"] == "reached",
        "return_status": result["return_status"],
        "stop_reason": result["stop_reason"],
        "max_tip_error_m": float(np.max(result["tip_errors_m"])),
        "min_stability_margin": float(np.min(result["stability_margins"])),
        "build": {tag: b.backend for tag, b in problem.builds.items()},
    }
