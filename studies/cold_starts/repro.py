"""One configuration of a cold-start run again, with everything printed: the actuation, the loads,
the Python and generated solves (status, strategy, tip) and the end of the fine load path.

    python -m studies.cold_starts.repro ROBOT MODEL INDEX [--count N] [--seed S] [--cosserat-steps K]

Configuration INDEX of a run is ``configurations(robot, N, seed)[INDEX]`` with N the run's largest
per-robot count (the draw depends on it): 5000 for the run in the README.
"""

from __future__ import annotations

import argparse

from ctr_casadi.codegen.backend import using

from .checks import fine_load_path, outcome
from .configurations import configurations, study_robots
from .run import model_pair, pcs_label


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(prog="python -m studies.cold_starts.repro", description=__doc__.splitlines()[0])
    parser.add_argument("robot", choices=sorted(study_robots()))
    parser.add_argument("model", help="cosserat, or a PCS label of the run: pcs, pcs-1x10, pcs-twin, ...")
    parser.add_argument("index", type=int)
    parser.add_argument("--count", type=int, default=5000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cosserat-steps", type=int, default=40)
    args = parser.parse_args(argv)
    if args.model != "cosserat":
        pcs_label(args.model)  # a bad label: one line and a non-zero exit
    actuation, case, loads = configurations(study_robots()[args.robot], max(args.count, args.index + 1), args.seed)[args.index]
    model, generated = model_pair(args.robot, args.model, args.cosserat_steps)
    with using("vm"):  # the Python solve, whatever CTR_CASADI_BACKEND says
        python = model.solve(actuation, loads)
    c = generated.solve(actuation, loads)
    fine = fine_load_path(model, generated, actuation, loads)
    print(actuation, f"load case {case}", loads, sep="\n")
    for label, sol in (("python", python), ("C", c)):
        print(f"{label:7s} {outcome(sol, model, fine):16s} {sol.status.name} ({sol.strategy}) tip {sol.tip_position}")
    print(f"fine    {fine.outcome:16s} tip {fine.tip}")
    return {"python": python, "c": c, "fine": fine}


if __name__ == "__main__":
    main()
