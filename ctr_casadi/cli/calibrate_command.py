"""``ctr-casadi calibrate`` and ``ctr-casadi predict``: fit a robot to measured tips, predict tips.

    ctr-casadi calibrate ROBOT DATA.csv -o CALIBRATED.toml [--free NAME ...] [--loss LOSS]
                         [--pieces N] [--json]
    ctr-casadi predict CALIBRATED.toml ACTUATIONS.csv -o TIPS.csv

ROBOT: a preset name or a .toml robot file. DATA.csv: measured tips in the columns of
``ctr_casadi.calibrate.data`` (alpha_<i>_rad, beta_<i>_m, tip_x_m, tip_y_m, tip_z_m, optional
tip_direction_*; innermost tube first, SI). ACTUATIONS.csv: the alpha/beta columns only (other
columns ignored). TIPS.csv: tip_x_m, tip_y_m, tip_z_m per row in the measurement frame (empty
where a row has no valid shape). The row kernels are compiled as ``$CTR_CASADI_BACKEND`` says
(auto, c, vm; the project's backend variable), default auto.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from ..calibrate import CalibrationSettings, calibrate, predict_tips, read_measured_tips
from ..calibrate.data import POSITION_COLUMNS, actuation_columns
from ..calibrate.solver import DEFAULT_FREE
from ..calibrate.settings import LOSSES
from ..description.robot_file import load_robot
from .arguments import check_output_path


def register(sub) -> None:
    fit = sub.add_parser("calibrate", help="fit a robot's physical parameters to measured tips",
                         description="Fit precurvatures, stiffness ratios, lengths, joint offsets and the registration "
                                     "to measured tips (exact Jacobians); write the calibrated robot file.")
    fit.add_argument("robot", help="a preset name or a .toml robot file (the nominal robot)")
    fit.add_argument("data", help="measured tips CSV (columns: ctr_casadi.calibrate.data)")
    fit.add_argument("-o", "--output", required=True, help="the calibrated robot file to write (.toml)")
    fit.add_argument("--free", nargs="+", default=list(DEFAULT_FREE),
                     help="parameters or groups to fit (default: %(default)s)")
    fit.add_argument("--loss", choices=LOSSES, default="linear", help="least-squares loss (default linear)")
    fit.add_argument("--pieces", type=int, default=1, help="PCS order-4 pieces per section (default 1)")
    fit.add_argument("--json", action="store_true", help="print the calibration summary as JSON")
    fit.set_defaults(run=run_calibrate)
    predict = sub.add_parser("predict", help="tips of a calibrated robot in its measurement frame",
                             description="Predict tips for commanded actuations with a calibrated robot file.")
    predict.add_argument("robot", help="a (calibrated) .toml robot file or a preset name")
    predict.add_argument("actuations", help="CSV with columns alpha_<i>_rad, beta_<i>_m (commanded)")
    predict.add_argument("-o", "--output", required=True, help="the tips CSV to write")
    predict.add_argument("--pieces", type=int, default=1, help="PCS order-4 pieces per section (default 1)")
    predict.set_defaults(run=run_predict)


def _settings(**fields) -> CalibrationSettings:
    return CalibrationSettings(backend=os.environ.get("CTR_CASADI_BACKEND", "auto"), **fields)


def run_calibrate(args) -> int:
    check_output_path("-o", args.output, (".toml",))
    robot = load_robot(args.robot)
    data = read_measured_tips(args.data, robot.n_tubes)
    result = calibrate(robot, data, free=tuple(args.free),
                       settings=_settings(loss=args.loss, resolution=args.pieces))
    result.robot.to_file(args.output)
    if args.json:
        print(json.dumps(result.summary(), allow_nan=False))
    else:
        before, after = result.error_statistics(result.nominal_tip_errors), result.error_statistics()
        print(f"calibrated {len(data) - int(result.excluded.sum())} rows in {result.time_s:.1f} s: tip error "
              f"mean {before['mean']:.3f} -> {after['mean']:.3f} mm, max {before['max']:.3f} -> {after['max']:.3f} mm")
        for name in result.free:
            print(f"  {name:20s} {result.parameters[name]:+.6g}  (nominal {result.nominal[name]:+.6g}, "
                  f"std {result.std[name]:.3g})")
        for name, reason in result.held.items():
            print(f"  {name:20s} held at nominal: {reason}")
        print(f"wrote {args.output}")
    return 0 if result.converged else 1


def _read_actuations(path, n_tubes: int) -> np.ndarray:
    with Path(path).open(newline="") as handle:
        reader = csv.DictReader(handle)
        columns = actuation_columns(n_tubes)
        missing = [c for c in columns if c not in (reader.fieldnames or [])]
        if missing:
            raise ValueError(f"{path}: missing columns {', '.join(missing)}")
        try:
            Q = np.array([[float(row[c]) for c in columns] for row in reader])
        except ValueError:
            raise ValueError(f"{path}: columns {', '.join(columns)} must hold numbers") from None
    if not len(Q):
        raise ValueError(f"{path}: no data rows")
    return Q


def run_predict(args) -> int:
    robot = load_robot(args.robot)
    Q = _read_actuations(args.actuations, robot.n_tubes)
    tips = predict_tips(robot, Q, _settings(resolution=args.pieces))
    with Path(args.output).open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(POSITION_COLUMNS)
        writer.writerows([["" if not np.isfinite(v) else f"{v:.17g}" for v in row] for row in tips])
    missing = int((~np.isfinite(tips).all(axis=1)).sum())
    print(f"wrote {len(tips)} tips to {args.output}" + (f" ({missing} rows without a valid shape)" if missing else ""))
    return 0 if not missing else 1
