"""Derivatives of solved shapes that need a model: exact tip Jacobians and compliance by the
implicit function theorem on the model's graph."""

from . import jacobians
from .jacobians import rotation_vector, tip_jacobian_function, tip_jacobians

__all__ = ["jacobians", "rotation_vector", "tip_jacobian_function", "tip_jacobians"]
