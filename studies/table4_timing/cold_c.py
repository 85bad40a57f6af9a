"""Cold generated Cosserat and PCS solves under the Table 3 forces: the load continuation on the
model's coarse twin against the continuation on the model itself, over the Table 4 configurations.

    python -m studies.table4_timing.cold_c [--quick] [--output DIR] [--count N] [--steps 12 40]
        [--pcs 1x10 2x5] [--repeats 3]

Per model (Cosserat with ``--steps`` RK4 steps per segment, no point-force slots; PCS
``ORDERxPIECES`` with ``--pcs``, the default two point-force slots as in Table 4, with its coarse
twin) three libraries are generated (``VARIANTS``): the default one
(``CodegenSettings.coarse_continuation``: the ramp runs on the twin and the root is polished on
the model), one with ``coarse_continuation=False`` (the ramp on the model itself), and the
default with ``corrector_broyden_iterations=0`` (fast_newton alone in the ramp, the unloaded
solve and the polish: the policy before ``policy.broyden``; not with ``--quick``). Each configuration is solved cold
(``GeneratedModel.solve_tip``, cold) ``--repeats`` times by each, in alternation,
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
    parser.add_argument("--pcs", nargs="+", default=None,
                        help="PCS models ORDERxPIECES_PER_SECTION (default 1x10 2x5, quick none)")
    parser.add_argument("--repeats", type=int, default=None, help="cold solves per configuration and library (default 3, quick 1)")


def timed_solves(generated, encoded, repeats: int, all_times: bool = False) -> tuple[np.ndarray, list]:
    """(best time per configuration [s] (``all_times``: every pass's), the first pass's
    (converged, status, tip) per configuration)."""
    times, results = np.full((repeats, len(encoded)), np.inf), []
    for rep in range(repeats):
        for k, (q, w) in enumerate(encoded):
            start = time.perf_counter()
            out = generated.solve_tip(q, w)
            times[rep, k] = time.perf_counter() - start
            if rep == 0:
                results.append((bool(out.converged), int(out.status), np.array(out.tip_position, dtype=float)))
    return (times if all_times else times.min(axis=0)), results


#: The libraries of a row: the default (the twin's ramp, Broyden's corrector, ``policy.broyden``),
#: the ramp on the model itself, and the default with fast_newton alone (the policy before Broyden).
VARIANTS = {"twin": {}, "own": {"coarse_continuation": False}, "newton": {"corrector_broyden_iterations": 0}}


def compare(label: str, model, configurations, repeats: int, progress: Progress,
            variants: tuple = tuple(VARIANTS)) -> dict:
    """One table row: the ``variants`` libraries (twin and own always) on ``configurations``; they
    alternate configuration by configuration, so that a loaded machine slows them alike."""
    libraries = {name: codegen.generate(model, settings=CodegenSettings(with_jacobians=False, **VARIANTS[name]))
                 for name in variants}
    loads = cc.presets.table3_loads()
    encoded = [model.encode(actuation, loads)[:2] for actuation in configurations]
    results = {name: [] for name in libraries}
    times = {name: np.full((repeats, len(encoded)), np.inf) for name in libraries}
    for k, pair in enumerate(encoded):
        for name, generated in libraries.items():
            passes, (result,) = timed_solves(generated, [pair], repeats, all_times=True)
            times[name][:, k] = passes[:, 0]
            results[name].append(result)
    best = {name: t.min(axis=0) for name, t in times.items()}
    progress.step(label)
    r_twin, r_own = results["twin"], results["own"]
    both = [(a[2], b[2]) for a, b in zip(r_twin, r_own) if a[0] and b[0]]
    row = {
        "model": label, "configurations": len(configurations),
        "twin_median_ms": 1e3 * float(np.median(best["twin"])), "twin_mean_ms": 1e3 * float(np.mean(best["twin"])),
        "own_median_ms": 1e3 * float(np.median(best["own"])), "own_mean_ms": 1e3 * float(np.mean(best["own"])),
        "median_speedup": float(np.median(best["own"]) / np.median(best["twin"])),
        "twin_converged": sum(r[0] for r in r_twin), "own_converged": sum(r[0] for r in r_own),
        "statuses_agree": sum(a[1] == b[1] for a, b in zip(r_twin, r_own)),
        "max_tip_difference_m": max((float(np.linalg.norm(a - b)) for a, b in both), default=float("nan")),
    }
    if "newton" not in results:
        return row
    r_newton = results["newton"]
    before = [(a[2], b[2]) for a, b in zip(r_twin, r_newton) if a[0] and b[0]]
    return row | {
        "fast_newton_only_mean_ms": 1e3 * float(np.mean(best["newton"])),
        "broyden_mean_speedup": float(np.mean(best["newton"]) / np.mean(best["twin"])),
        "fast_newton_only_converged": sum(r[0] for r in r_newton),
        "fast_newton_only_statuses_agree": sum(a[1] == b[1] for a, b in zip(r_twin, r_newton)),
        "max_tip_difference_to_fast_newton_only_m": max((float(np.linalg.norm(a - b)) for a, b in before),
                                                        default=float("nan")),
    }


def main(argv=None) -> dict:
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    count = args.count or (3 if args.quick else 50)
    steps = args.steps or ([6] if args.quick else [12, 40])
    repeats = args.repeats or (1 if args.quick else 3)
    configurations = random_table2_configurations(count, seed=args.seed)
    pcs = args.pcs if args.pcs is not None else ([] if args.quick else ["1x10", "2x5"])
    robot = cc.presets.table2()
    models = {f"Cosserat, {s} RK4 steps/segment, 0 slots": cc.CosseratModel(robot, steps_per_segment=s, point_force_slots=0)
              for s in steps}
    for spec in pcs:
        order, pieces = (int(v) for v in spec.split("x"))
        models[f"PCS order {order}, N={pieces}, 2 slots"] = cc.PCSModel(robot, pieces_per_section=pieces, order=order,
                                                                           coarse_twin=True)
    progress = Progress(len(models), "cold C", enabled=not args.no_progress)
    # --quick (the test suite's run) skips the fast_newton-only library: one build less
    variants = ("twin", "own") if args.quick else tuple(VARIANTS)
    rows = [compare(label, model, configurations, repeats, progress, variants) for label, model in models.items()]
    write_table(rows, args.output / "cold_c", title="Cold generated Cosserat and PCS solves under the Table 3 forces")
    summary = {"rows": rows, "environment": environment_note(), "repeats": repeats}
    path = args.output / "cold_c.json"  # beside the Table 4 study's own summary.json
    path.write_text(json.dumps(summary, indent=2, default=str))
    print(f"wrote {path}; all outputs of this run are in {args.output.resolve()}")
    return summary


if __name__ == "__main__":
    main()
