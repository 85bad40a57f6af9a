"""Figs. 11-12 of the paper: the Table 5 two-tube robot, free (Fig. 11) and with a 10 g tip weight
(Fig. 12): J_e against the Cosserat model and solve time against pieces per section (1 to 20),
orders 1 and 2, box plots over the configurations of the Table 6 paths. The paper's reference is
its measured robot (not available): ours is the Cosserat model, so J_e here is the
discretization error alone, without the paper's "disturbance wrenches" (clearance, friction, ...).

    python -m studies.fig11_12_pieces.run [--quick] [--output DIR] [--stride K]
"""

from __future__ import annotations

import json

import ctr_casadi as cc
from ctr_casadi.models.pcc import PCCModel
from ctr_casadi.models.pcs import PCSModel
from studies.common import (write_summary, Progress, box_plot, compare_to_reference, environment_note, parse_arguments,
                            summarize, table6_configurations, tip_weight, write_table)

NAME = "fig11_12_pieces"


def _arguments(parser) -> None:
    parser.add_argument("--stride", type=int, default=None, help="keep every K-th Table 6 sample (default 40, quick 400)")


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    stride = args.stride or (400 if args.quick else 40)
    pieces_list = [1, 5] if args.quick else [1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20]
    robot = cc.presets.table5()
    configurations = table6_configurations(stride)
    reference = cc.CosseratModel(robot, steps_per_segment=20 if args.quick else 40)
    models = {"PCC": PCCModel(robot)}
    for pieces in pieces_list:
        for order in (1, 2):
            models[f"order {order}, N={pieces}"] = PCSModel(robot, pieces_per_section=pieces, order=order)
    summary_rows, all_rows = [], []
    for figure, grams in (("fig11_free", 0.0), ("fig12_10g", 10.0)):
        loads = tip_weight(grams) if grams else None
        progress = Progress(len(configurations), f"{figure}", not args.no_progress)
        rows = compare_to_reference(models, reference, configurations, loads, progress)
        for row in rows:
            row["case"] = figure
            row["tip_weight_g"] = grams
        all_rows += rows
        pcs_rows = [r for r in rows if r["model"] != "reference"]
        summary_rows += summarize(pcs_rows, "je_percent", ["case", "model"])
        for order in (1, 2):
            labels = ["PCC"] + [f"order {order}, N={p}" for p in pieces_list]
            box_plot({label: [r["je_percent"] for r in pcs_rows if r["model"] == label and r["converged"]] for label in labels},
                     args.output / f"{figure}_je_order{order}.png", "J_e vs Cosserat [% of l_1]",
                     f"{figure}: J_e against pieces per section (order {order}; {len(configurations)} configurations, n = converged solves per box)",
                     log_scale=True)
            box_plot({label: [1e3 * r["solve_time_s"] for r in pcs_rows if r["model"] == label and r["converged"]] for label in labels},
                     args.output / f"{figure}_time_order{order}.png", "solve time [ms]",
                     f"{figure}: cold solve time (Python) against pieces per section (order {order})", log_scale=True)
    times = summarize([r for r in all_rows if r["model"] != "reference"], "solve_time_s", ["case", "model"])
    for entry, time_entry in zip(summary_rows, times):
        entry["median_solve_time_ms"] = 1e3 * time_entry["median_solve_time_s"]
    write_table(all_rows, args.output / "je_all")
    write_table(summary_rows, args.output / "je_summary", title="J_e against Cosserat [% of l_1] and cold solve time")
    summary = {"quick": bool(args.quick), "environment": environment_note(), "configurations": len(configurations),
               "stride": stride, "non_converged_rows": sum(1 for r in all_rows if not r["converged"]), "summary": summary_rows}
    write_summary(args.output, summary, default=str)
    for figure in ("fig11_free", "fig12_10g"):  # the headline: the most accurate model of each case
        rows = [entry for entry in summary_rows if entry["case"] == figure]
        best = min(rows, key=lambda entry: entry["mean_je_percent"])
        print(f"{figure}: best {best['model']} (mean J_e {best['mean_je_percent']:.3g} %, max {best['max_je_percent']:.3g} %, "
              f"median {best.get('median_solve_time_ms', float('nan')):.3g} ms); {len(configurations)} configurations, "
              f"{summary['non_converged_rows']} non-converged rows in all")
    return summary


if __name__ == "__main__":
    main()
