"""ctr_casadi: shapes of externally loaded concentric tube robots, built as CasADi graphs."""

from . import codegen, jacobians, presets
from .batch import solve_batch
from .cosserat import CosseratModel
from .loads import DEFAULT_GRAVITY, Loads
from .paths import PathResult, PathSettings, follow_path
from .pcc import PCCModel
from .pcs import PCSModel
from .robot import Actuation, Robot, Tube
from .solution import Solution
from .solver import SolverSettings

__all__ = [
    "Actuation",
    "CosseratModel",
    "DEFAULT_GRAVITY",
    "Loads",
    "PathResult",
    "PathSettings",
    "PCCModel",
    "PCSModel",
    "follow_path",
    "Robot",
    "Solution",
    "SolverSettings",
    "Tube",
    "codegen",
    "jacobians",
    "solve_batch",
    "presets",
]
