"""Calibration of a robot's physical parameters to measured tips, with exact Jacobians.

``calibrate(robot, data, free=(...), loads=None, settings=CalibrationSettings())`` fits named
physical parameters (``parameters``: precurvatures and their planes, stiffness ratios, nu,
lengths, joint offsets, optional direction-dependent joint lags (backlash / friction dead band,
``rotation_lag_<i>``, ``translation_lag_<i>``: off unless freed), the registration of the measurement
frame) to ``MeasuredTips`` (``data``: commanded actuations, measured tips, optional tip directions,
optional motion signs (else ``motion_signs`` of the row order); CSV by ``read_measured_tips``) and
returns a ``CalibrationResult`` (``result``): the calibrated ``Robot`` with its ``Calibration``
block, standard deviations, correlations, the parameters the data do not determine
(``identifiability``), residuals and ``predict``. The derivatives are exact, by the implicit
function theorem on the model's graph (``kernels``); the rows are solved with warm starts
(``rows``); the fit is ``scipy.optimize.least_squares`` (``solver``, ``problem``).
"""

from .data import MeasuredTips, motion_signs, read_measured_tips, write_measured_tips
from .parameters import ParameterSpace
from .result import CalibrationResult, predict_tips
from .settings import CalibrationSettings
from .solver import calibrate

__all__ = ["CalibrationResult", "CalibrationSettings", "MeasuredTips", "ParameterSpace", "calibrate", "motion_signs",
           "predict_tips", "read_measured_tips", "write_measured_tips"]
