"""What a robot and its loads are: tubes, actuation, loads, the paper's presets, input checks.

The first layer: it knows nothing of CasADi graphs, models or solvers.
"""

from . import presets
from .calibration import Calibration
from .loads import DEFAULT_GRAVITY, Loads
from .robot import LENGTH_TOLERANCE, TUBE_PARAMETERS, Actuation, Robot, Tube, invalid_actuations, validate_actuations

__all__ = ["Actuation", "Calibration", "DEFAULT_GRAVITY", "LENGTH_TOLERANCE", "Loads", "Robot", "TUBE_PARAMETERS", "Tube", "presets",
           "invalid_actuations", "validate_actuations"]
