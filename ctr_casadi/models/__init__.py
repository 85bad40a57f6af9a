"""The shape models: one file of physics each, all ``ShapeModel`` s with ONE CasADi graph
``graph(z, q, w, p)``, and the ``Solution`` every solve returns.

- ``cosserat``: the exact Cosserat-rod model (Rucker et al. 2010), RK4;
- ``pcs``: the seed paper's piecewise-constant-strain model (and its paper formulation);
- ``pcc``: the piecewise-constant-curvature baseline (closed form, no loads);
- ``physics``: the bending law, torsion equation, boundary conditions and exact arcs they share.
"""

from .base import ShapeModel
from .cosserat import CosseratModel
from .pcc import PCCModel
from .pcs import PCSModel
from .solution import Solution

__all__ = ["CosseratModel", "PCCModel", "PCSModel", "ShapeModel", "Solution"]
