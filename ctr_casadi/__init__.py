"""ctr_casadi: shapes of externally loaded concentric tube robots, built as CasADi graphs.

The package reads top-down in layers (docs/architecture.md): ``description`` (robots, loads,
presets) -> ``layout`` (named vectors, segments) -> ``numerics`` (convergence, Newton,
continuation, Lyapunov loop) -> ``models`` (one file of physics each) -> ``analysis`` (tip
Jacobians) -> ``codegen`` (generated C) -> ``apps`` (paths, batches, Rerun, figures) ->
``cli`` and ``bench``.
"""

from . import calibrate, codegen
from . import design
from .analysis import jacobians
from .apps.batch import solve_batch
from .apps.paths import PathResult, PathSettings, follow_path
from .description import presets
from .description.loads import DEFAULT_GRAVITY, Loads
from .description.calibration import Calibration
from .description.robot import Actuation, Robot, Tube
from .description.robot_file import load_robot  # also attaches Robot.from_file / Robot.to_file
from .models.cosserat import CosseratModel
from .models.pcc import PCCModel
from .models.pcs import PCSModel
from .models.solution import Solution
from .numerics.settings import SolverSettings
from .numerics.status import SolveStatus

__all__ = [
    "Actuation",
    "Calibration",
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
    "SolveStatus",
    "Tube",
    "load_robot",
    "codegen",
    "jacobians",
    "solve_batch",
    "presets",
]
