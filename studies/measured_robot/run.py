"""Calibrating a real three-tube robot's physical parameters to 914 measured tips.

    python -m studies.measured_robot.run [--quick] [--output DIR] [--holdout FILE] [--no-lag]

Data: ``data/measured_tips.csv`` (Ha & Dupont's lab, hjhdog1/ConcentricTubes; ``data/README.md``),
mapped to our conventions by ``conventions.py``. Reports the nominal model's tip error, the
calibrated one in-sample (all rows fitted) and on a time split (fit the first 70 % of the rows,
test on the rest), the residual's diagnostics, the fitted model against Cosserat at the
calibrated parameters, figures and a Rerun recording. ``--holdout FILE`` (rows in the columns of
the shipped data) reports the all-rows calibration's errors on those rows as
``holdout_tip_error_mm``; without it, ``holdout_tip_error_mm`` is the time split's test rows.
``--quick``: every 8th row, the kernels in CasADi's VM, a few evaluations (the test suite).
``--no-lag``: without the joint lags of the two rotated tubes (``LAG_FREE``).

Motion signs (what the lags multiply) come from the COMMANDED history of the whole shipped
trajectory (``MeasuredTips.with_motion_signs``, the calibration's default dead bands), before any
subsampling or split: the held-out tail keeps the signs its own history gives, continuing from the
fitted rows; ``--holdout`` rows are taken as continuing the shipped trajectory (their signs are those
of the shipped rows followed by them).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ctr_casadi.calibrate import CalibrationSettings, calibrate
from ctr_casadi.calibrate.data import motion_signs
from studies.common import parse_arguments

from . import evaluation, figures
from .conventions import DATA, nominal_robot, read_source

NAME = "measured_robot"
#: Fitted: the precurvature of every tube and its plane (= alpha offset), the stiffness of the
#: inner and middle tubes relative to the outer one, nu, the inner tube's lengths and the inner and
#: middle tubes' translation offsets (the outer tube's base is the plate: beta = 0, no offset), the
#: registration. Whatever the data cannot determine is reported and held (``identifiability``).
FREE = ("precurvature", "alpha_offset", "stiffness_0", "stiffness_1", "poisson_ratio", "curved_length_0",
        "straight_length_0", "beta_offset_0", "beta_offset_1", "registration")
QUICK_FREE = ("precurvature", "alpha_offset", "stiffness_0", "registration")
#: The direction-dependent lag of the two rotated joints (inner and middle tube; the outer tube
#: never rotates, so its sign is always 0): on by default, ``--no-lag`` leaves it out.
LAG_FREE = ("rotation_lag_0", "rotation_lag_1")
TRAIN_FRACTION = 0.7


def _extra(parser):
    parser.add_argument("--holdout", type=Path, default=None,
                        help="CSV of rows in the shipped data's columns: report the calibrated model's errors on them")
    parser.add_argument("--no-lag", action="store_true", help="fit without the rotated joints' direction-dependent lag")


def _fit(data, free, settings):
    return calibrate(nominal_robot(), data, free=free, settings=settings)


def _report(result, data, lengths) -> dict:
    return {"before": evaluation.statistics_mm(result.nominal_tip_errors, lengths),
            "after": evaluation.statistics_mm(result.tip_errors, lengths)}


def _figures(out: Path, time_s, data, in_sample, split, split_index, test_tips):
    errors = {"nominal": in_sample.nominal_tip_errors * 1e3, "calibrated, all rows fitted": in_sample.tip_errors * 1e3}
    split_errors = np.concatenate([split.tip_errors, np.linalg.norm(test_tips - data.tip_positions[split_index:], axis=1)])
    errors["calibrated on the first 70 %"] = split_errors * 1e3
    figures.error_along_trajectory(out / "tip_error_along_trajectory.png", time_s, errors, time_s[split_index])
    predicted = data.tip_positions + in_sample.residuals
    figures.three_views(out / "tips_three_views.png", data.tip_positions * 1e3, {"calibrated (all rows)": predicted * 1e3})
    figures.recording(out / "measured_robot.rrd", time_s, data.tip_positions, {"calibrated": predicted})


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _extra)
    data, time_s = read_source(DATA)
    shipped = data
    settings, free = CalibrationSettings(), FREE
    data = data.with_motion_signs(settings.rotation_dead_band, settings.translation_dead_band)
    if args.quick:
        keep = np.arange(0, len(data), 8)
        data, time_s = data.rows(keep), time_s[keep]
        settings, free = CalibrationSettings(backend="vm", max_evaluations=6, max_refits=0), QUICK_FREE
    free = free if args.no_lag else free + LAG_FREE
    robot = nominal_robot()
    lengths = evaluation.exposed_lengths(robot, data.actuations)
    in_sample = _fit(data, free, settings)
    split_index = int(round(TRAIN_FRACTION * len(data)))
    split = _fit(data.rows(slice(0, split_index)), free, settings)
    test_tips = split.predict(data.actuations[split_index:], motion_signs=data.motion_signs[split_index:])
    test_errors = np.linalg.norm(test_tips - data.tip_positions[split_index:], axis=1)
    summary = {"rows": len(data), "free": list(free), "joint_lag": not args.no_lag,
               "in_sample": _report(in_sample, data, lengths),
               "time_split": {"train_rows": split_index, "test_rows": len(data) - split_index,
                              "train_after": evaluation.statistics_mm(split.tip_errors, lengths[:split_index]),
                              "test_before": evaluation.statistics_mm(in_sample.nominal_tip_errors[split_index:],
                                                                      lengths[split_index:]),
                              "test_after": evaluation.statistics_mm(test_errors, lengths[split_index:])},
               "calibration": in_sample.summary(), "time_split_calibration": split.summary(),
               "diagnostics": evaluation.residual_diagnostics(data.motion_signs, data.actuations, in_sample.residuals),
               "cosserat_gap": evaluation.cosserat_gap(in_sample, data.actuations, data.motion_signs,
                                                       np.linspace(0, len(data) - 1, 3 if args.quick else 24).astype(int))}
    if args.holdout is not None:
        holdout, _ = read_source(args.holdout)
        history = np.vstack([shipped.actuations, holdout.actuations])
        signs = motion_signs(history, settings.rotation_dead_band, settings.translation_dead_band)[len(shipped):]
        errors = np.linalg.norm(in_sample.predict(holdout.actuations, motion_signs=signs) - holdout.tip_positions, axis=1)
        summary.update(holdout_tip_error_mm=evaluation.statistics_mm(errors), calibration_time_s=in_sample.time_s,
                       holdout_source=str(args.holdout))
    else:
        summary.update(holdout_tip_error_mm=summary["time_split"]["test_after"], calibration_time_s=split.time_s,
                       holdout_source="time split: the last 30 % of the shipped rows")
    in_sample.robot.to_file(args.output / "calibrated_robot.toml")
    _figures(args.output, time_s, data, in_sample, split, split_index, test_tips)
    (args.output / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps({k: summary[k] for k in ("in_sample", "time_split", "holdout_tip_error_mm", "calibration_time_s")},
                     indent=1))
    return summary


if __name__ == "__main__":
    main()
