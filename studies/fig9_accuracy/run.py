"""Fig. 9 of the paper: accuracy J_e of PCS (10 pieces per section, orders 1 and 2) and PCC against
the Cosserat model over 50 random configurations of the Table 2 robot, for the Table 3 point forces
and for a distributed force (lumped per eq. 38 in PCS).

    python -m studies.fig9_accuracy.run [--quick] [--output DIR] [--count N]
"""

from __future__ import annotations

import json

import ctr_casadi as cc
from ctr_casadi.models.pcc import PCCModel
from ctr_casadi.models.pcs import PCSModel
from studies.common import (write_summary, Progress, box_plot, compare_to_reference, environment_note, paper_load_cases,
                            parse_arguments, random_table2_configurations, summarize, write_table)

NAME = "fig9_accuracy"
#: What the paper reports for the helical model (Fig. 9 and its text): (max, mean) J_e [%].
PAPER = {"point force": (5.5, 4.0), "distributed force": (3.0, 2.5)}


def _arguments(parser) -> None:
    parser.add_argument("--count", type=int, default=None, help="random configurations (default 50, quick 3)")


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    count = args.count or (3 if args.quick else 50)
    robot = cc.presets.table2()
    pieces = 10
    reference = cc.CosseratModel(robot, steps_per_segment=20 if args.quick else 40)
    models = {
        "PCS order 1 (paper), N=10": PCSModel(robot, pieces_per_section=pieces, order=1),
        "PCS order 2, N=10": PCSModel(robot, pieces_per_section=pieces, order=2),
        "PCC": PCCModel(robot),
    }
    configurations = random_table2_configurations(count, seed=args.seed)
    rows, summary_rows = [], []
    for case, loads in paper_load_cases().items():
        progress = Progress(count, f"fig9 {case}", not args.no_progress)
        case_rows = compare_to_reference(models, reference, configurations, loads, progress)
        for row in case_rows:
            row["load_case"] = case
        rows += case_rows
        stats = summarize([r for r in case_rows if r["model"] != "reference"], "je_percent", ["load_case", "model"])
        for entry in stats:
            if entry["model"].startswith("PCS order 1"):
                entry["paper_max_je_percent"], entry["paper_mean_je_percent"] = PAPER[case]
        summary_rows += stats
        box_plot({m: [r["je_percent"] for r in case_rows if r["model"] == m and r["converged"]] for m in models},
                 args.output / f"fig9_{case.replace(' ', '_')}.png", "J_e [% of l_1]",
                 f"Fig. 9 ({case}): tip error vs Cosserat, {count} configurations",
                 reference_lines={"paper helical max": PAPER[case][0], "paper helical mean": PAPER[case][1]},
                 log_scale=True)
    write_table(rows, args.output / "je_all")
    write_table(summary_rows, args.output / "je_summary", title="J_e against Cosserat [% of l_1]")
    failed = sum(1 for r in rows if not r["converged"])
    summary = {"quick": bool(args.quick), "environment": environment_note(), "configurations": count,
               "non_converged_rows": failed, "summary": summary_rows}
    write_summary(args.output, summary, default=str)
    for entry in summary_rows:  # the headline: each model's worst and mean J_e per load case
        print(f"{entry['load_case']:<17} {entry['model']:<26} J_e max {entry['max_je_percent']:.3g} %, "
              f"mean {entry['mean_je_percent']:.3g} % ({entry['count']} converged)")
    print(f"{count} configurations, {failed} non-converged rows")
    return summary


if __name__ == "__main__":
    main()
