"""The study's figures: tip error along the trajectory, measured vs predicted tips in three views
(matplotlib PNG), and a Rerun recording of both tip sets along the trajectory."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import rerun as rr  # noqa: E402


def error_along_trajectory(path: Path, time_s, errors_mm: dict, split_time: float | None) -> None:
    """One line per named error series [mm] against time; the time split as a vertical line."""
    figure, axis = plt.subplots(figsize=(9, 3.5))
    for label, errors in errors_mm.items():
        axis.plot(time_s, errors, lw=0.9, label=label)
    if split_time is not None:
        axis.axvline(split_time, color="k", ls="--", lw=0.8, label="time split (fit before, test after)")
    axis.set_xlabel("time [s]")
    axis.set_ylabel("tip error [mm]")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=130)
    plt.close(figure)


def three_views(path: Path, measured_mm, predicted_mm: dict) -> None:
    """Measured tips and each named prediction [mm] in the x-y, x-z and y-z planes."""
    figure, axes = plt.subplots(1, 3, figsize=(13, 4.3))
    for axis, (i, j) in zip(axes, ((0, 1), (0, 2), (1, 2))):
        axis.plot(measured_mm[:, i], measured_mm[:, j], "k.", ms=2, label="measured")
        for label, tips in predicted_mm.items():
            axis.plot(tips[:, i], tips[:, j], ".", ms=2, alpha=0.7, label=label)
        axis.set_xlabel("xyz"[i] + " [mm]")
        axis.set_ylabel("xyz"[j] + " [mm]")
        axis.set_aspect("equal", adjustable="datalim")
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8, markerscale=4)
    figure.tight_layout()
    figure.savefig(path, dpi=130)
    plt.close(figure)


def recording(path: Path, time_s, measured_m, predicted_m: dict) -> None:
    """A Rerun recording (own RecordingStream, as ``apps.rerun_logging``): ``tips/measured`` and
    ``tips/<label>`` as point clouds [m] (whole trajectory), and per time step ``tip/<label>``
    points and ``error/<label>`` scalars [mm] on the ``time`` timeline."""
    stream = rr.RecordingStream("ctr_casadi_measured_robot")
    stream.save(str(path))
    stream.log("tips/measured", rr.Points3D(measured_m, radii=3e-4, colors=(0, 0, 0)), static=True)
    colors = ((230, 85, 13), (49, 130, 189), (49, 163, 84))
    for (label, tips), color in zip(predicted_m.items(), colors):
        keep = np.isfinite(tips).all(axis=1)
        stream.log(f"tips/{label}", rr.Points3D(tips[keep], radii=3e-4, colors=color), static=True)
        errors = np.linalg.norm(tips - measured_m, axis=1) * 1e3
        stream.send_columns(f"error/{label}", indexes=[rr.TimeColumn("time", duration=time_s[keep])],
                            columns=rr.Scalars.columns(scalars=errors[keep]))
        stream.send_columns(f"tip/{label}", indexes=[rr.TimeColumn("time", duration=time_s[keep])],
                            columns=rr.Points3D.columns(positions=tips[keep]).partition([1] * int(keep.sum())))
    stream.send_columns("tip/measured", indexes=[rr.TimeColumn("time", duration=time_s)],
                        columns=rr.Points3D.columns(positions=measured_m).partition([1] * len(measured_m)))
    stream.flush()
