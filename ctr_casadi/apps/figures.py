"""Matplotlib figures of solutions and paths, drawn without a display.

Figures are built as ``matplotlib.figure.Figure`` objects on the Agg canvas (no pyplot, no global
backend switch), so they render on a headless machine and leave the caller's pyplot state alone.

- ``plot_backbones``: 3-D backbones of one or several solutions with equal axis scaling; with a
  ``reference`` (e.g. the Cosserat solution) each other model's tip gets a sphere (3-D) or circle
  (2-D projection) whose radius is its tip error, as in the paper's Figs. 7, 8 and 14;
- ``plot_tip_trajectory``: the tip along a followed path, snaps marked;
- ``plot_path_statistics``: iterations, residual, solve time and stability margin per step;
- ``plot_path_overview``: the three above in one figure (the CLI's ``--plot``);
- ``plot_point_cloud``: three projections of many tip positions coloured by a quantity (a
  workspace).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

from ..description.robot import Robot
from ..models.solution import Solution

#: Line colours of overlaid models (first = first solution).
MODEL_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
_PROJECTIONS = {"3d": None, "xz": (0, 2), "yz": (1, 2), "xy": (0, 1)}
_MM = 1e3  # figures are drawn in millimetres


def new_figure(width: float = 7.0, height: float = 5.0) -> Figure:
    """A Figure on the Agg canvas (renders without a display), with constrained layout so that
    labels, legends and titles never overlap or get clipped."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def wrap_title(text: str, width: int = 110) -> str:
    """A long title broken into lines of at most ``width`` characters."""
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) if text else text


def tidy_ticks(ax, integer_y: bool = False) -> None:
    """At most five ticks per axis (3-D tick labels otherwise run together); integer y ticks
    where counts are plotted."""
    for axis in (ax.xaxis, ax.yaxis) + ((ax.zaxis,) if hasattr(ax, "zaxis") else ()):
        axis.set_major_locator(MaxNLocator(5))
    if integer_y:
        ax.yaxis.set_major_locator(MaxNLocator(5, integer=True))


def save_figure(fig: Figure, path, dpi: int = 120) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix, e.g. .png); returns the path."""
    path = Path(path)
    if path.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ValueError(f"figure path must end in .png, .pdf or .svg, got {str(path)!r}")
    fig.savefig(path, dpi=dpi, bbox_inches="tight")  # legends placed beside an axes stay in
    return path


def set_equal_3d(ax, points: np.ndarray) -> None:
    """Equal scaling on all three axes: a cube around ``points`` (k, 3)."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    low, high = points.min(axis=0), points.max(axis=0)
    centre = (low + high) / 2
    half = max(float(np.max(high - low)) / 2, 1e-9) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    # zoom < 1 keeps the z label inside the panel (beside another panel it would overlap)
    ax.set_box_aspect((1, 1, 1), zoom=0.82)


def _tube_segments(solution: Solution, robot: Robot | None):
    """[(tube index, points (k, 3))] of each tube's exposed part; one piece if ``robot`` is None."""
    if robot is None or solution.actuation is None:
        return [(0, solution.backbone)]
    tips = solution.actuation.tip_arc_lengths(robot)
    parts = []
    for i in range(robot.n_tubes):
        inside = solution.arc_length <= tips[i] + 1e-12
        parts.append((i, solution.backbone[inside]))
    return parts


def _sphere(ax, centre, radius, color) -> None:
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    ax.plot_wireframe(
        centre[0] + radius * np.cos(u) * np.sin(v),
        centre[1] + radius * np.sin(u) * np.sin(v),
        centre[2] + radius * np.cos(v),
        color=color, linewidth=0.4, alpha=0.5,
    )


def plot_backbones(
    solutions: Solution | Sequence[Solution],
    path=None,
    *,
    robot: Robot | None = None,
    labels: Sequence[str] | None = None,
    reference: Solution | None = None,
    projection: str = "3d",
    ax=None,
    title: str | None = None,
    legend: bool = True,
) -> Figure:
    """Backbones of ``solutions`` overlaid, in mm, with equal axis scaling; written to ``path``
    if given (``save_figure``). Returns the figure.

    With ``robot`` each tube's exposed part is drawn thicker the further out the tube is. With
    ``reference`` (drawn on top as a black dashed line, so it shows even where a model lies on
    it) every solution's tip gets a sphere (``projection="3d"``) or a circle (``"xz"``, ``"yz"``,
    ``"xy"``) of radius = its tip distance to the reference, and the legend gives
    J_e = distance / l_1 in % (paper eq. 37). ``legend=False`` leaves the legend to the caller
    (``plot_backbone_views`` draws one for all panels).
    """
    if isinstance(solutions, Solution):
        solutions = [solutions]
    solutions = list(solutions)
    if not solutions:
        raise ValueError("solutions must contain at least one Solution")
    if projection not in _PROJECTIONS:
        raise ValueError(f"projection must be one of {', '.join(_PROJECTIONS)}, got {projection!r}")
    if labels is None:
        labels = [sol.model for sol in solutions]
    if len(labels) != len(solutions):
        raise ValueError(f"labels must have one entry per solution ({len(solutions)}), got {len(labels)}")
    axes_of = _PROJECTIONS[projection]
    if ax is None:
        fig = new_figure(7.5, 6.0)
        ax = fig.add_subplot(projection="3d") if axes_of is None else fig.add_subplot()
    fig = ax.figure
    everything = []
    for k, (sol, label) in enumerate(zip(solutions, labels)):
        color = MODEL_COLORS[k % len(MODEL_COLORS)]
        everything += _draw_backbone(ax, sol, robot, axes_of, label, color, width=1.8, style="-", alpha=0.8, zorder=2)
        if reference is not None:
            everything.append(_draw_tip_error(ax, sol, reference, axes_of, color))
    if reference is not None:
        everything += _draw_backbone(ax, reference, robot, axes_of, f"{reference.model} (reference)", "black",
                                     width=1.1, style=(0, (4, 2)), alpha=1.0, zorder=4)
    _finish_axes(ax, np.vstack(everything), axes_of)
    if legend:
        if axes_of is None:  # beside the 3-D box, which a legend inside would cover
            ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.05, 1.0))
        else:
            ax.legend(fontsize=7, loc="best")
    if title:
        ax.set_title(wrap_title(title, 60), fontsize=9)
    if path is not None:
        save_figure(fig, path)
    return fig


def _draw_backbone(ax, sol, robot, axes_of, label, color, *, width, style, alpha, zorder) -> list:
    """Draw each tube of one solution (thicker further out); returns the points drawn [mm]."""
    drawn = []
    for i, points in _tube_segments(sol, robot):
        pts = points * _MM
        drawn.append(pts)
        kwargs = dict(color=color, linewidth=width + 0.9 * i, linestyle=style, alpha=alpha, zorder=zorder,
                      label=label if i == 0 else None)
        if axes_of is None:
            ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], **kwargs)
        else:
            ax.plot(pts[:, axes_of[0]], pts[:, axes_of[1]], **kwargs)
    return drawn


def _draw_tip_error(ax, sol, reference, axes_of, color) -> np.ndarray:
    """The sphere/circle of radius = tip distance to the reference; returns its bounding points."""
    tip = sol.tip_position * _MM
    error = float(np.linalg.norm(sol.tip_position - reference.tip_position)) * _MM
    exposed = float(reference.arc_length[-1]) * _MM
    label = f"J_e = {100 * error / exposed:.2f} % ({error:.2f} mm)"
    if axes_of is None:
        _sphere(ax, tip, error, color)
        ax.scatter(*tip, color=color, s=14, label=label, zorder=5)
    else:
        ax.add_patch(Circle((tip[axes_of[0]], tip[axes_of[1]]), error, fill=False, color=color, linewidth=0.8))
        ax.scatter(tip[axes_of[0]], tip[axes_of[1]], color=color, s=14, label=label, zorder=5)
    return np.vstack([tip - error, tip + error])


def _finish_axes(ax, points, axes_of) -> None:
    names = "xyz"
    if axes_of is None:
        set_equal_3d(ax, points)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
    else:
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel(f"{names[axes_of[0]]} [mm]")
        ax.set_ylabel(f"{names[axes_of[1]]} [mm]")
        ax.grid(True, linewidth=0.3)
    tidy_ticks(ax)
    ax.tick_params(labelsize=7)


def plot_backbone_views(
    solutions: Solution | Sequence[Solution],
    path=None,
    *,
    robot: Robot | None = None,
    labels: Sequence[str] | None = None,
    reference: Solution | None = None,
    title: str | None = None,
) -> Figure:
    """``plot_backbones`` in three panels (3-D, x-z and y-z), so that a strongly bent robot that
    looks straight from one side shows its shape, with one legend below them; written to
    ``path`` if given."""
    fig = new_figure(15.0, 6.0)
    for k, projection in enumerate(("3d", "xz", "yz")):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d" if projection == "3d" else None)
        plot_backbones(solutions, robot=robot, labels=labels, reference=reference, projection=projection, ax=ax,
                       legend=False)
    handles, names = fig.axes[1].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncols=min(len(names), 4), fontsize=8)
    if title:
        fig.suptitle(wrap_title(title), fontsize=10)
    if path is not None:
        save_figure(fig, path)
    return fig


def plot_tip_trajectory(result, robot: Robot | None = None, *, ax=None, shapes: int = 5, title: str | None = None) -> Figure:
    """The tip along a ``PathResult`` (mm, equal axes), coloured by path length, snaps as red
    crosses, with ``shapes`` evenly spaced backbones drawn faintly."""
    if len(result) == 0:
        raise ValueError("result has no steps")
    if ax is None:
        fig = new_figure(6.5, 6.0)
        ax = fig.add_subplot(projection="3d")
    fig = ax.figure
    tips = result.tip_positions * _MM
    everything = [tips]
    if shapes > 0:
        for k in np.unique(np.linspace(0, len(result) - 1, shapes).round().astype(int)):
            sol = result.steps[k].solution
            for i, points in _tube_segments(sol, robot):
                pts = points * _MM
                everything.append(pts)
                ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color="0.6", linewidth=0.8 + 1.0 * i, alpha=0.7)
    ax.plot(tips[:, 0], tips[:, 1], tips[:, 2], color="0.3", linewidth=0.6)
    scatter = ax.scatter(tips[:, 0], tips[:, 1], tips[:, 2], c=result.path_s * _MM, cmap="viridis", s=6)
    fig.colorbar(scatter, ax=ax, shrink=0.6, pad=0.12, label="path length [mm]")
    ax.scatter(*tips[0], color="green", s=30, marker="o", label="start")
    ax.scatter(*tips[-1], color="black", s=30, marker="s", label="end")
    snaps = result.snaps
    if snaps:
        snap_tips = tips[snaps]
        ax.scatter(snap_tips[:, 0], snap_tips[:, 1], snap_tips[:, 2], color="red", marker="x", s=60, label="snap")
    failed = [step.index for step in result.steps if not step.solution.converged]
    if failed:
        ax.scatter(*tips[failed].T, color="orange", marker="^", s=30, label="not converged")
    set_equal_3d(ax, np.vstack(everything))
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    tidy_ticks(ax)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title(wrap_title(title or f"tip trajectory ({result.model}, {len(result)} steps)", 60), fontsize=9)
    return fig


def plot_path_statistics(result, *, fig: Figure | None = None, axes=None, title: str | None = None) -> Figure:
    """Iterations (``Solution.iterations``: rootfinder calls or chord steps), residual norm, solve
    time and stability margin against the step."""
    if len(result) == 0:
        raise ValueError("result has no steps")
    if axes is None:
        fig = fig or new_figure(6.5, 6.5)
        axes = fig.subplots(4, 1, sharex=True)
    fig = axes[0].figure
    steps = np.arange(len(result))
    converged = np.array([step.solution.converged for step in result.steps])
    residual = np.maximum(result.residual_norms, 1e-17)  # log axis: an exact zero sits on the floor
    panels = (
        (result.iterations, "iterations\n(Solution.iterations)", False),
        (residual, "residual (max-abs) [1/m]", True),
        (result.solve_times * 1e3, "solve time [ms]", False),
        (result.stability_margins, "stability margin\n(min singular value)", True),
    )
    axes[0].yaxis.set_major_locator(MaxNLocator(5, integer=True))  # iterations are counts
    counts = np.asarray(result.iterations, dtype=float)
    if counts.size and np.ptp(counts) < 2:  # constant counts: an integer range around them, not +-5 %
        axes[0].set_ylim(counts.min() - 1, counts.max() + 1)
    axes[-1].xaxis.set_major_locator(MaxNLocator(8, integer=True))  # so are steps
    for ax, (values, label, log) in zip(axes, panels):
        ax.plot(steps, values, color="#1f77b4", linewidth=0.9, marker=".", markersize=2)
        if (~converged).any():
            ax.plot(steps[~converged], np.asarray(values)[~converged], "^", color="orange", markersize=4,
                    label="not converged")
        for k in result.snaps:
            ax.axvline(k, color="red", linewidth=0.8, alpha=0.7)
        positive = np.asarray(values, dtype=float)
        positive = positive[np.isfinite(positive) & (positive > 0)]
        # a log axis only where the values span decades (else its tick labels read 9x10^-1)
        if log and positive.size and positive.max() > 20 * positive.min():
            ax.set_yscale("log")
        ax.set_ylabel(label, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, linewidth=0.3)
    axes[-1].set_xlabel("path step")
    axes[0].set_title(title or f"solver statistics ({result.model}; red lines: snaps)", fontsize=9)
    return fig


def plot_path_overview(result, robot: Robot | None = None, title: str | None = None) -> Figure:
    """Shapes and tip trajectory (left) beside the solver statistics (right): the CLI's --plot."""
    fig = new_figure(13.0, 6.5)
    grid = fig.add_gridspec(4, 2, width_ratios=(1.1, 1.0))
    ax3d = fig.add_subplot(grid[:, 0], projection="3d")
    plot_tip_trajectory(result, robot, ax=ax3d)
    axes = [fig.add_subplot(grid[0, 1])]
    axes += [fig.add_subplot(grid[r, 1], sharex=axes[0]) for r in range(1, 4)]
    plot_path_statistics(result, axes=axes)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def plot_point_cloud(points: np.ndarray, values: np.ndarray, value_label: str, *, title: str | None = None,
                     max_points: int = 200_000, seed: int = 0) -> Figure:
    """The x-z, y-z and x-y projections of ``points`` (K, 3) [m], each point coloured by
    ``values`` (K,) with one shared colour bar labelled ``value_label``. At most ``max_points``
    (a random subset, same for every panel) are drawn, larger values on top so that the extreme
    of the quantity is visible where points overlap."""
    points, values = np.asarray(points, dtype=float), np.asarray(values, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (K, 3), got {points.shape}")
    if values.shape != (len(points),):
        raise ValueError(f"values must have shape ({len(points)},), got {values.shape}")
    if len(points) == 0 or not (np.isfinite(points).all() and np.isfinite(values).all()):
        raise ValueError("points and values must be non-empty and finite")
    rng = np.random.default_rng(seed)
    shown = rng.permutation(len(points))[:max_points]
    shown = shown[np.argsort(values[shown], kind="stable")]
    xyz, c = points[shown] * _MM, values[shown]
    fig = new_figure(13.0, 4.6)
    axes = fig.subplots(1, 3)
    size = float(np.clip(2e4 / len(shown), 0.5, 12.0))  # fewer points, bigger dots
    for ax, (i, j) in zip(axes, ((0, 2), (1, 2), (0, 1))):
        cloud = ax.scatter(xyz[:, i], xyz[:, j], c=c, s=size, cmap="viridis", vmin=c.min(), vmax=c.max(),
                           linewidths=0, rasterized=True)
        ax.set_xlabel("xyz"[i] + " [mm]")
        ax.set_ylabel("xyz"[j] + " [mm]")
        ax.set_title(f"{'xyz'[i]}-{'xyz'[j]} projection")
        ax.set_aspect("equal", adjustable="datalim")
        tidy_ticks(ax)
    fig.colorbar(cloud, ax=list(axes), shrink=0.85, label=value_label)
    shown_note = f" ({len(shown)} drawn)" if len(shown) < len(points) else ""
    fig.suptitle(wrap_title((title or f"{len(points)} points") + shown_note))
    return fig
