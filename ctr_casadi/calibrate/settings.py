"""The settings of a calibration: the model it fits, the least-squares solver, the identifiability
rules."""

from __future__ import annotations

from dataclasses import dataclass

from ..codegen import backend as codegen_backend
from ..codegen.functions import BACKENDS, FunctionBuildSettings
from ..description.validation import count, number, one_of, positive, setting, validate_fields
from ..models.cosserat import CosseratModel
from ..models.pcs import PCSModel

MODELS = ("pcs", "cosserat")
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")


@dataclass(frozen=True)
class CalibrationSettings:
    """How ``calibrate`` fits (module docstring)."""

    model: str = setting("pcs", one_of(*MODELS))
    """The model fitted: "pcs" (order ``order``, ``resolution`` pieces per section) or "cosserat"
    (``resolution`` RK4 steps per segment)."""
    resolution: int = setting(1, count(1, 1000))
    """Pieces per section (PCS) or RK4 steps per segment (Cosserat). PCS order 4 with 1 piece is
    within 0.1 mm of Cosserat-40 on a 3-tube robot of 0.17-0.24 m (the study's README)."""
    order: int = setting(4, one_of(1, 2, 4))
    """PCS order (1, 2 or 4); ignored for Cosserat."""
    tolerance: float = setting(1e-10, positive())
    """Max-abs residual [1/m] at which a row's shape counts as solved."""
    max_newton_steps: int = setting(15, count(1, 200))
    """Mapped Newton steps per evaluation before a row is solved on its own (``rows``)."""
    loss: str = setting("linear", one_of(*LOSSES))
    """Loss of ``scipy.optimize.least_squares``: "linear" (plain least squares, the only one for
    which the reported standard deviations are the Gauss-Newton ones) or a robust loss."""
    loss_scale: float = setting(1e-3, positive())
    """The residual [m] where a robust loss turns from quadratic to robust (f_scale)."""
    direction_weight: float = setting(0.0, number(0.0))
    """Weight [m/rad] of the tip-direction residuals (needs measured directions); 0: positions only."""
    max_evaluations: int = setting(200, count(1))
    """Evaluations of all rows allowed per fit (least_squares' max_nfev)."""
    step_tolerance: float = setting(1e-10, positive())
    """xtol and ftol of least_squares (relative change of the scaled parameters / of the cost)."""
    min_singular_ratio: float = setting(1e-6, number(0.0, 1.0))
    """Identifiability: a direction of the column-normalized Jacobian whose singular value is below
    this times the largest is not determined; its largest parameter is held at its nominal value."""
    max_relative_std: float = setting(0.5, positive())
    """Identifiability: a fitted parameter whose standard deviation exceeds this times its scale
    (``ParameterSpace.scales``) is not determined; held at its nominal value, the rest refitted."""
    max_correlation: float = setting(0.9999, number(0.0, 1.0))
    """Identifiability: of two fitted parameters correlated beyond this, the one with the larger
    relative standard deviation is held at its nominal value."""
    max_refits: int = setting(3, count(0, 20))
    """Rounds of "hold what the last fit could not determine, fit again"."""
    threads: int = setting(2, count(1, 256))
    """Threads of the mapped row kernels."""
    derivative_directions: int = setting(8, count(1, 64))
    """Forward directions per derivative sweep in the kernels (``graph_with_directions``)."""
    rotation_dead_band: float = setting(1e-3, number(0.0))
    """Dead band [rad] of the motion signs derived from the rows' order when the data carry none
    (``data.motion_signs``): a rotation must turn back by more than this to flip its sign."""
    translation_dead_band: float = setting(1e-5, number(0.0))
    """The same for translations [m]."""
    backend: str = setting("auto", one_of(*BACKENDS))
    """Compile the row kernels: "c", "vm" (never), or "auto": as ``model.solve`` does
    (``$CTR_CASADI_BACKEND`` / ``codegen.backend.configure``; compiled when a C compiler exists)."""

    def __post_init__(self):
        validate_fields(self)

    def build_model(self, robot, point_force_slots: int = 0):
        """The model this calibration fits, on ``robot``."""
        if self.model == "cosserat":
            return CosseratModel(robot, steps_per_segment=self.resolution, point_force_slots=point_force_slots)
        return PCSModel(robot, pieces_per_section=self.resolution, order=self.order, point_force_slots=point_force_slots)

    def build_settings(self) -> FunctionBuildSettings:
        backend = codegen_backend.resolved_backend() if self.backend == "auto" else self.backend
        return FunctionBuildSettings(backend=backend)
