"""Figs. 13-14 of the paper: weights of 0, 5, 10, 15, 20, 30 and 50 g at the tip of the Table 5
robot, PCS with 5 pieces per section: J_e (against the Cosserat model) per weight over the Table 6
path configurations, and the shapes at 0, 15 and 50 g (actuators locked at the paths' common start
q_aI) with error spheres.

    python -m studies.fig13_14_tip_weight.run [--quick] [--output DIR] [--stride K]
"""

from __future__ import annotations

import json

import numpy as np

import ctr_casadi as cc
from ctr_casadi.models.pcs import PCSModel
from studies.common import (write_summary, Progress, box_plot, compare_to_reference, environment_note, parse_arguments,
                            summarize, table6_configurations, tip_weight, write_table)

NAME = "fig13_14_tip_weight"
WEIGHTS_G = (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 50.0)


def _arguments(parser) -> None:
    parser.add_argument("--stride", type=int, default=None, help="keep every K-th Table 6 sample (default 40, quick 400)")


def plot_shapes(robot, models, reference, path) -> list[dict]:
    """Fig. 14: shapes at q_aI under 0, 15 and 50 g, each with a sphere of radius = tip error."""
    from ctr_casadi.apps.figures import new_figure, plot_backbones, save_figure

    actuation = cc.presets.table6_start()
    fig = new_figure(14, 6.0)
    rows = []
    for k, grams in enumerate((0.0, 15.0, 50.0)):
        loads = tip_weight(grams) if grams else None
        exact = reference.solve(actuation, loads)
        rows_for = {}
        solutions, labels = [], []
        for label, model in models.items():
            sol = model.solve(actuation, loads)
            solutions.append(sol)
            labels.append(label)
            rows.append({"tip_weight_g": grams, "model": label, "converged": sol.converged and exact.converged,
                         "tip_error_mm": 1e3 * float(np.linalg.norm(sol.tip_position - exact.tip_position)),
                         "je_percent": 100 * exact.tip_error(sol)})
        # the paper's own solver (Lyapunov loop on the paper formulation), not drawn
        lyapunov = PCSModel(robot, pieces_per_section=5, order=1, formulation="paper", solver="lyapunov")
        sol = lyapunov.solve(actuation, loads)
        rows.append({"tip_weight_g": grams, "model": "PCS order 1, N=5, paper formulation + Lyapunov loop",
                     "converged": sol.converged and exact.converged, "iterations": sol.iterations,
                     "tip_error_mm": 1e3 * float(np.linalg.norm(sol.tip_position - exact.tip_position)),
                     "je_percent": 100 * exact.tip_error(sol)})
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        plot_backbones(solutions, robot=robot, labels=labels, reference=exact, ax=ax,
                       title=f"{grams:g} g (F = {9.81 * grams:.1f} mN)", legend=False)
        # each panel's own legend (its J_e values) below it, where it covers nothing
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncols=2)
    save_figure(fig, path)
    print(f"wrote {path}")
    return rows


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    stride = args.stride or (400 if args.quick else 40)
    weights = (0.0, 15.0, 50.0) if args.quick else WEIGHTS_G
    robot = cc.presets.table5()
    configurations = table6_configurations(stride)
    reference = cc.CosseratModel(robot, steps_per_segment=20 if args.quick else 40)
    models = {"PCS order 1 (paper), N=5": PCSModel(robot, pieces_per_section=5, order=1),
              "PCS order 2, N=5": PCSModel(robot, pieces_per_section=5, order=2)}
    all_rows = []
    for grams in weights:
        progress = Progress(len(configurations), f"tip weight {grams:g} g", not args.no_progress)
        rows = compare_to_reference(models, reference, configurations, tip_weight(grams) if grams else None, progress)
        for row in rows:
            row["tip_weight_g"] = grams
        all_rows += rows
    pcs_rows = [r for r in all_rows if r["model"] != "reference"]
    summary_rows = summarize(pcs_rows, "je_percent", ["tip_weight_g", "model"])
    reference_failures = {g: sum(1 for r in all_rows if r["model"] == "reference" and r["tip_weight_g"] == g and not r["converged"]) for g in weights}
    pcs_failures = {}
    for entry in summary_rows:
        g, label = entry["tip_weight_g"], entry["model"]
        entry["not_converged"] = sum(1 for r in pcs_rows if r["tip_weight_g"] == g and r["model"] == label and not r["converged"])
    for label in models:
        box_plot({f"{g:g} g": [r["je_percent"] for r in pcs_rows if r["model"] == label and r["tip_weight_g"] == g and r["converged"]] for g in weights},
                 args.output / f"fig13_je_{'order1' if 'order 1' in label else 'order2'}.png", "J_e vs Cosserat [% of l_1]",
                 f"Fig. 13: {label}, {len(configurations)} configurations", log_scale=True)
    shape_rows = plot_shapes(robot, models, reference, args.output / "fig14_shapes.png")
    write_table(all_rows, args.output / "je_all")
    write_table(summary_rows, args.output / "je_summary", title="J_e against Cosserat per tip weight [% of l_1]")
    write_table(shape_rows, args.output / "fig14_shapes", title="Fig. 14: tip errors at q_aI")
    summary = {"quick": bool(args.quick), "environment": environment_note(), "configurations": len(configurations),
               "reference_failures": {str(k): v for k, v in reference_failures.items()}, "summary": summary_rows,
               "shapes": shape_rows}
    write_summary(args.output, summary, default=str)
    for label in models:  # the headline: J_e at the heaviest tip weight, and the failures
        heaviest = [e for e in summary_rows if e["model"] == label and e["tip_weight_g"] == max(weights)]
        worst = f"max J_e {heaviest[0]['max_je_percent']:.3g} %, mean {heaviest[0]['mean_je_percent']:.3g} %" \
            if heaviest else "no converged solve"
        print(f"{label} at {max(weights):g} g: {worst}")
    print(f"{len(configurations)} configurations per weight; reference failures {sum(reference_failures.values())}, "
          f"PCS failures {sum(e['not_converged'] for e in summary_rows)}")
    return summary


if __name__ == "__main__":
    main()
