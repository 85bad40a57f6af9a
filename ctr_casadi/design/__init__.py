"""Design optimization of concentric tube robots (IPOPT on the PCS model's graph): choose tube
fields (precurvature, lengths, diameters) of a robot of 1-6 tubes so that it reaches a set of
targets under a load, above a stability floor, optionally inside an access corridor; verified by
cold PCS and Cosserat solves. ``optimize`` is the one call; ``DesignProblem`` the pieces;
``problem_file`` reads the TOML problem of ``ctr-casadi design`` (docs/design.md).
"""

from .corridor import Corridor
from .optimization import DesignResult, optimize
from .parameters import FREE_PARAMETERS, DesignSpace
from .problem import DesignProblem
from .settings import DesignSettings

__all__ = ["Corridor", "DesignProblem", "DesignResult", "DesignSettings", "DesignSpace", "FREE_PARAMETERS",
           "optimize"]
