"""Cold generated Cosserat solves under the Table 3 forces: the load continuation on the model's
coarse twin against the continuation on the model itself, over the Table 4 configurations.

    python -m studies.table4_timing.cold_c [--quick] [--output DIR] [--count N] [--steps 12 40] [--repeats 3]

Per model (Cosserat with ``--steps`` RK4 steps per segment, no point-force slots) two libraries
are generated: the default one (``CodegenSettings.coarse_continuation``: the ramp runs on the twin
with 2 RK4 steps per segment and the root is polished on the model) and one with
``coarse_continuation=False`` (the ramp on the model itself). Each configuration is solved cold
(``GeneratedModel.solve_tip`` from the zero guess) ``--repeats`` times by each, in alternation,
and its best time kept; the table gives the median and mean over the configurations, the converged
counts, whether the statuses agree and the largest tip distance where both converged. Times are
wall times of the Python call (the foreign call is almost all of it).
"""

from __future__ import annotations

import json
import time

import numpy as np

import ctr_casadi as cc
from ctr_casadi import codegen
from ctr_casadi.codegen import CodegenSettings
from studies.common import Progress, environment_note, parse_arguments, random_table2_configurations, write_table

NAME = "table4_timing"


def _arguments(parser) -> None:
    parser.add_argument("--count", type=int, default=None, help="random configurations (default 50, quick 3)")
    parser.add_argument("--steps", type=int, nargs="+", default=None, help="RK4 steps per segment (default 12 40, quick 6)")
    parser.add_argument("--repeats", type=int, default=None, help="cold solves per configuration and library (default 3, quick 1)")


def timed_solves(generated, encoded, repeats: int) -> tuple[np.ndarray, list]:
    """(best time per configuration [s], the first pass's (converged, status, tip) per configuration)."""
    times, results = np.full((repeats, len(encoded)), np.inf), []
    for rep in range(repeats):
        for k, (q, w) in enumerate(encoded):
            start = time.perf_counter()
            out = generated.solve_tip(q, w)
            times[rep, k] = time.perf_counter() - start
            if rep == 0:
                results.append((bool(out.converged), int(out.status), np.array(out.tip_position, dtype=float)))
    return times.min(axis=0), results


def compare(steps: int, configurations, repeats: int, progress: Progress) -> dict:
    """One table row: the twin's library against the model-only one on ``configurations``."""
    model = cc.CosseratModel(cc.presets.table2(), steps_per_segment=steps, point_force_slots=0)
    twin = codegen.generate(model, with_jacobians=False)
    own = codegen.generate(model, settings=CodegenSettings(coarse_continuation=False, with_jacobians=False))
    loads = cc.presets.table3_loads()
    encoded = [model.encode(actuation, loads)[:2] for actuation in configurations]
    t_twin, r_twin = timed_solves(twin, encoded, repeats)
    t_own, r_own = timed_solves(own, encoded, repeats)
    progress.step(f"Cosserat-{steps}")
    both = [(a[2], b[2]) for a, b in zip(r_twin, r_own) if a[0] and b[0]]
    return {
        "model": f"Cosserat, {steps} RK4 steps/segment, 0 slots", "configurations": len(configurations),
        "twin_median_ms": 1e3 * float(np.median(t_twin)), "twin_mean_ms": 1e3 * float(np.mean(t_twin)),
        "own_median_ms": 1e3 * float(np.median(t_own)), "own_mean_ms": 1e3 * float(np.mean(t_own)),
        "median_speedup": float(np.median(t_own) / np.median(t_twin)),
        "twin_converged": sum(r[0] for r in r_twin), "own_converged": sum(r[0] for r in r_own),
        "statuses_agree": sum(a[1] == b[1] for a, b in zip(r_twin, r_own)),
        "max_tip_difference_m": max((float(np.linalg.norm(a - b)) for a, b in both), default=float("nan")),
    }


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    count = args.count or (3 if args.quick else 50)
    steps = args.steps or ([6] if args.quick else [12, 40])
    repeats = args.repeats or (1 if args.quick else 3)
    configurations = random_table2_configurations(count, seed=args.seed)
    progress = Progress(len(steps), "cold C", enabled=not args.no_progress)
    rows = [compare(s, configurations, repeats, progress) for s in steps]
    write_table(rows, args.output / "cold_c", title="Cold generated Cosserat solves under the Table 3 forces")
    summary = {"rows": rows, "environment": environment_note(), "repeats": repeats}
    path = args.output / "cold_c.json"  # beside the Table 4 study's own summary.json
    path.write_text(json.dumps(summary, indent=2, default=str))
    print(f"wrote {path}; all outputs of this run are in {args.output.resolve()}")
    return summary


if __name__ == "__main__":
    main()
