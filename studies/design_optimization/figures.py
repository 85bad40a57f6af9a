"""The design study's figures: the verified robots of the fixed and the optimized design with
their targets (matplotlib), and the anatomy case -- the optimized robots inside the access
corridor, drawn with matplotlib (3-D and the bending plane, nodes dotted) and as a Rerun
recording. Each row passed in is a ``report.verify`` row (its ``_pcs`` and ``_cosserat``
solutions).
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from ctr_casadi.apps.figures import new_figure, save_figure, set_equal_3d
from ctr_casadi.apps.rerun_logging import RerunLogger, RerunSink
from ctr_casadi.design.corridor import Corridor


def _draw_robots(ax, rows, color, label):
    for j, row in enumerate(rows):
        backbone = 1e3 * row["_pcs"].backbone
        ax.plot(backbone[:, 0], backbone[:, 1], backbone[:, 2], color=color, lw=1, label=label if j == 0 else None)
        if "_cosserat" in row:
            cos = 1e3 * row["_cosserat"].backbone
            ax.plot(cos[:, 0], cos[:, 1], cos[:, 2], color="C1", lw=0.7, ls="--", label="Cosserat" if j == 0 else None)


def plot_shapes(problem, rows_fixed: list[dict], rows_free: list[dict], path) -> None:
    targets = 1e3 * problem.settings.targets()
    fig = new_figure(11, 5)
    for column, (rows, title) in enumerate(((rows_fixed, "Table 2 design (best reachable)"), (rows_free, "optimized design"))):
        ax = fig.add_subplot(1, 2, column + 1, projection="3d")
        _draw_robots(ax, rows, "C0", "PCS (verified cold solve)")
        ax.scatter(targets[:, 0], targets[:, 1], targets[:, 2], color="red", marker="x", s=40, label="targets")
        set_equal_3d(ax, np.vstack([1e3 * r["_pcs"].backbone for r in rows] + [targets]))
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]", labelpad=12)  # clear of the tick labels ("-20" ran into it)
        ax.set_zlabel("z [mm]")
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=7)
    save_figure(fig, path)
    print(f"wrote {path}")


def _tube_surface(corridor: Corridor, around: int = 24):
    """(P, around, 3) rings of the lumen radius around the centreline points (frames carried
    along the polyline from the exit's normal and binormal)."""
    centre = corridor.points
    tangents = np.gradient(centre, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    normals, b = np.empty_like(centre), np.empty_like(centre)
    normal = corridor.exit_normal()
    for j in range(len(centre) - 1, -1, -1):
        normal = normal - (normal @ tangents[j]) * tangents[j]
        normals[j] = normal / np.linalg.norm(normal)
        b[j] = np.cross(tangents[j], normals[j])
    phi = np.linspace(0, 2 * np.pi, around)
    r = corridor.radii()[:, None, None]
    return centre[:, None, :] + r * (np.cos(phi)[None, :, None] * normals[:, None, :] + np.sin(phi)[None, :, None] * b[:, None, :])


def plot_corridor(problem, rows: list[dict], path) -> None:
    corridor = problem.settings.corridor
    targets = 1e3 * problem.settings.targets()
    surface = 1e3 * _tube_surface(corridor)
    fig = new_figure(12, 5.5)
    for column, view in enumerate(("3d", "xz")):
        ax = fig.add_subplot(1, 2, column + 1, projection="3d" if view == "3d" else None)
        everything = [targets, surface.reshape(-1, 3)]
        if view == "3d":
            ax.plot_wireframe(surface[:, :, 0], surface[:, :, 1], surface[:, :, 2], color="0.6", lw=0.3)
        else:
            centre = 1e3 * corridor.points  # the walls in the x-z plane (the study's bending plane)
            tangent = np.gradient(centre[:, [0, 2]], axis=0)
            normal = np.column_stack([tangent[:, 1], -tangent[:, 0]]) / np.linalg.norm(tangent, axis=1, keepdims=True)
            for sign in (1, -1):
                wall = centre[:, [0, 2]] + sign * 1e3 * corridor.radii()[:, None] * normal
                ax.plot(wall[:, 0], wall[:, 1], color="0.4", lw=1.0, label="corridor wall" if sign == 1 else None)
        for j, row in enumerate(rows):
            backbone = 1e3 * row["_pcs"].backbone
            everything.append(backbone)
            kwargs = dict(color="C0", lw=1, label="optimized robot (verified cold solve)" if j == 0 else None)
            if view == "3d":
                ax.plot(backbone[:, 0], backbone[:, 1], backbone[:, 2], **kwargs)
            else:
                ax.plot(backbone[:, 0], backbone[:, 2], **kwargs)
                nodes = 1e3 * row["_pcs"].corners
                ax.plot(nodes[:, 0], nodes[:, 2], ".", color="C0", ms=2)
        if view == "3d":
            ax.scatter(targets[:, 0], targets[:, 1], targets[:, 2], color="red", marker="x", s=40, label="targets")
            set_equal_3d(ax, np.vstack(everything))
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("y [mm]")
            ax.set_zlabel("z [mm]")
        else:
            ax.scatter(targets[:, 0], targets[:, 2], color="red", marker="x", s=40, label="targets")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [mm]")
            ax.set_ylabel("z [mm]")
            ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="upper left")
        ax.set_title("access corridor and optimized robot" + (" (x-z, nodes dotted)" if view == "xz" else ""), fontsize=9)
    save_figure(fig, path)
    print(f"wrote {path}")


def log_corridor_rerun(problem, rows: list[dict], path) -> None:
    """Every verified robot shape (one step each) with the corridor and the targets, to an .rrd."""
    corridor = problem.settings.corridor
    robot = problem.robot_of(np.asarray(rows[0]["_design"]))
    logger = RerunLogger(robot, RerunSink.save(path), application_id="ctr_casadi_design_corridor")
    logger.recording.log("robot/corridor", rr.LineStrips3D([corridor.points], radii=float(np.mean(corridor.radii())),
                                                          colors=[(160, 160, 160, 90)]), static=True)
    logger.recording.log("robot/corridor_exit", rr.Points3D([corridor.exit_point()], radii=float(corridor.radii()[-1]),
                                                           colors=[(120, 120, 120)]), static=True)
    logger.recording.log("robot/targets", rr.Points3D(problem.settings.targets(), radii=0.0008, colors=[(220, 0, 0)]),
                         static=True)
    logger.log_sequence([r["_pcs"] for r in rows], stability_margins=[r["stability_margin"] for r in rows])
    logger.close()
    print(f"wrote {path}")
