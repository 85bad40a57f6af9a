"""Workspace and design sweeps at scale.

    python -m studies.workspace_sweep.run [--quick] [--output DIR] [--samples N] [--tip-load F]
        [--dask-local WORKERS | --dask-address tcp://host:8786] [--starts K]

1. Workspace: N (default 1e6) random configurations of the Table 2 robot, drawn as one (N, 6)
   array (``studies.common.random_table2_actuations``: no ``Actuation`` objects), unloaded or
   under a tip force, solved by the vector batch (``ctr_casadi.apps.batch.solve_batch`` on the
   PCS model's generated library: neighbour order, the chained warm step, one chunk per thread);
   the converged tips are drawn as a point cloud (PNG) and logged to Rerun
   (``ctr_casadi.apps.rerun_logging``: ``workspace.rrd``). The table reports configurations per
   second and the time split: sampling, ordering, solve.
2. Design sweep: K starts of the design NLP of ``studies.design_optimization`` (random designs
   around Table 2) run in parallel, in local processes and/or on Dask (``dask.distributed``: a
   ``LocalCluster`` here, a real scheduler by address). The same function runs in both places.
"""

from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

import ctr_casadi as cc
from ctr_casadi.apps.figures import plot_point_cloud, save_figure
from ctr_casadi.models.pcs import PCSModel
from studies.common import environment_note, parse_arguments, random_table2_actuations, write_table
from studies.design_optimization.problem import DesignProblem, optimize_from
from studies.design_optimization.settings import DesignSettings

NAME = "workspace_sweep"
#: RK4 steps per segment of the Cosserat model the workspace model's tips are compared with.
REFERENCE_STEPS = 40


def _arguments(parser) -> None:
    parser.add_argument("--samples", type=int, default=None, help="workspace configurations (default 1e6, quick 2000)")
    parser.add_argument("--threads", type=int, default=2, help="threads of the batch")
    parser.add_argument("--pieces", type=int, default=1, help="PCS pieces per section of the workspace model")
    parser.add_argument("--order", type=int, default=4, choices=(1, 2, 4), help="PCS order of the workspace model")
    parser.add_argument("--tip-load", type=float, default=0.0,
                        help="force [N] along -y on the innermost tube's tip (default 0: unloaded)")
    parser.add_argument("--check", type=int, default=None,
                        help="rows re-solved one by one (cold, generated) to check the batch (default 200, quick 20)")
    parser.add_argument("--reference-check", type=int, default=None,
                        help=f"of the checked rows, this many also solved by Cosserat with {REFERENCE_STEPS} RK4 steps "
                             "per segment, for the model's tip error (default 100, quick 0)")
    parser.add_argument("--starts", type=int, default=None, help="starts of the design sweep (default 4, quick 2)")
    dask = parser.add_mutually_exclusive_group()
    dask.add_argument("--dask-local", type=int, metavar="WORKERS", default=None, help="also run the sweep on a Dask LocalCluster")
    dask.add_argument("--dask-address", default=None, help="also run the sweep on the Dask scheduler at this address")
    parser.add_argument("--no-codegen", action="store_true", help="batch through CasADi's virtual machine instead of generated C")


# --- workspace ------------------------------------------------------------------------------
def workspace_model(pieces: int, order: int = 4) -> PCSModel:
    """PCS on the Table 2 robot; no point-force slots (the sweep applies none). The default, order 4
    with 1 piece per section, is both cheaper and more accurate than order 2 with 3 (README)."""
    return PCSModel(cc.presets.table2(), pieces_per_section=pieces, order=order, point_force_slots=0)


def workspace_loads(tip_load: float) -> cc.Loads:
    return cc.Loads(tip_forces={0: (0.0, -tip_load, 0.0)}) if tip_load else cc.Loads()


def solve_workspace(Q: np.ndarray, pieces: int, threads: int, use_codegen: bool, tip_load: float, order: int = 4):
    """Tips of every row of Q (N, 6) through the vector batch; returns (the generated library or
    the model, BatchResult, info)."""
    from ctr_casadi import codegen
    from ctr_casadi.apps.batch import solve_batch

    model = workspace_model(pieces, order)
    info = {"order": order, "pieces_per_section": pieces, "threads": threads}
    if use_codegen:
        start = time.perf_counter()
        solver = codegen.generate(model, with_jacobians=False, with_batch_chain=True)
        info["solver"] = "generated C, chained warm step, " + ("compiled" if solver.rebuilt else "cached build")
        info["codegen_time_s"] = time.perf_counter() - start
    else:
        solver = model
        info["solver"] = "CasADi VM (fast_newton from the default guess)"
    result = solve_batch(solver, Q, workspace_loads(tip_load), threads=threads)
    return solver, result, info


def check_one_by_one(solver, Q: np.ndarray, result, rows: int, seed: int, tip_load: float,
                     reference_rows: int = 0) -> dict:
    """``rows`` random rows solved again one by one, cold (the generated solve from the zero
    guess, as ``GeneratedModel.solve``): converged counts and the largest tip difference; the
    first ``reference_rows`` of them also by Cosserat (``REFERENCE_STEPS``, CasADi's VM: no
    build), for the workspace model's own tip error."""
    from ctr_casadi.apps.batch import solve_batch
    from ctr_casadi.codegen.backend import using

    picked = np.sort(np.random.default_rng(seed).choice(len(Q), size=min(rows, len(Q)), replace=False))
    loads = workspace_loads(tip_load)
    single = solve_batch(solver, Q[picked], loads, guesses=np.zeros(solver.model.n_unknowns))
    both = single.converged & result.converged[picked]
    gap = np.linalg.norm(single.tip_position[both] - result.tip_position[picked][both], axis=1)
    row = {"check_rows": len(picked), "check_converged_one_by_one": int(single.converged.sum()),
           "check_converged_batch": int(result.converged[picked].sum()),
           "check_max_tip_difference_m": float(gap.max()) if gap.size else float("nan"),
           "check_tips_over_1e-9_m": int((gap > 1e-9).sum())}
    if reference_rows:
        reference = cc.CosseratModel(cc.presets.table2(), steps_per_segment=REFERENCE_STEPS, point_force_slots=0)
        errors = []
        with using("vm"):
            for k in picked[:reference_rows]:
                exact = reference.solve(cc.Actuation.from_q(Q[k]), loads)
                if exact.converged and result.converged[k]:
                    errors.append(np.linalg.norm(exact.tip_position - result.tip_position[k]))
        row["reference_rows"] = len(errors)
        row["tip_error_vs_cosserat_mean_um"] = 1e6 * float(np.mean(errors)) if errors else float("nan")
        row["tip_error_vs_cosserat_max_um"] = 1e6 * float(np.max(errors)) if errors else float("nan")
    return row


def workspace_summary(result, info: dict, sampling_time: float, tip_load: float) -> dict:
    """The workspace table's row: counts, configurations per second, the time split, tip ranges."""
    good = result.tip_position[result.converged]
    count = len(result)
    ordering = result.timings.get("ordering_s", 0.0)
    total = sampling_time + ordering + result.solve_time_s
    stages = np.bincount(result.stage + 1, minlength=5)  # -1 (not chained), 0, 1, 2, 3 (re-solved cold)
    stages = np.roll(stages, -1)  # 0, 1, 2, 3, -1
    radial = np.hypot(good[:, 0], good[:, 1])
    row = {
        "configurations": count, "converged": int(result.converged.sum()),
        "converged_percent": 100.0 * result.converged.mean(), "solver": info["solver"], "tip_load_N": tip_load,
        "order": info["order"], "pieces_per_section": info["pieces_per_section"], "threads": info["threads"],
        "sampling_time_s": sampling_time, "ordering_time_s": ordering, "solve_time_s": result.solve_time_s,
        "configurations_per_s": count / total, "solve_configurations_per_s": count / result.solve_time_s,
        "stages_0/1/2/cold/unchained": "/".join(str(int(n)) for n in stages),
        "x_range_mm": f"{1e3 * good[:, 0].min():.1f} .. {1e3 * good[:, 0].max():.1f}",
        "y_range_mm": f"{1e3 * good[:, 1].min():.1f} .. {1e3 * good[:, 1].max():.1f}",
        "z_range_mm": f"{1e3 * good[:, 2].min():.1f} .. {1e3 * good[:, 2].max():.1f}",
        "max_radial_mm": 1e3 * radial.max(),
    }
    if result.method == "chain":
        chained = result.stage >= 0
        row["mean_chord_steps"] = float(result.chord_steps[chained & (result.stage < 2)].mean())
        # Thread CPU time of the chain: what it cost whatever else held the cores.
        row["chain_cpu_us_per_configuration"] = 1e6 * sum(result.timings["chain_cpu_s"]) / count
    if "codegen_time_s" in info:
        row["codegen_time_s"] = info["codegen_time_s"]
    row.update(info.get("check", {}))
    return row


def plot_workspace(tips: np.ndarray, insertion: np.ndarray, path) -> None:
    """The converged tips in three projections, coloured by the innermost tube's tip arc length
    l_1 = L_1 - beta_1 (how far the robot is inserted)."""
    fig = plot_point_cloud(tips, insertion * 1e3, "innermost tip arc length l1 [mm]",
                           title=f"Table 2 robot: {len(tips)} converged tips (PCS, vector batch)")
    save_figure(fig, path, dpi=110)


def log_rerun(tips: np.ndarray, path, example: cc.Solution | None) -> None:
    """The point cloud (and one example shape) to an .rrd file through ``ctr_casadi.rerun_logging``."""
    import rerun as rr

    from ctr_casadi.apps.rerun_logging import RerunLogger, RerunSink

    logger = RerunLogger(cc.presets.table2(), RerunSink.save(path), application_id="ctr_casadi_workspace")
    z = tips[:, 2]
    shade = ((z - z.min()) / max(np.ptp(z), 1e-12) * 255).astype(np.uint8)
    colors = np.column_stack([shade, 80 * np.ones_like(shade), 255 - shade])
    logger.recording.log("workspace/tips", rr.Points3D(tips, colors=colors, radii=2e-4), static=True)
    if example is not None:
        logger.log_solution(example)
    logger.close()


# --- design sweep ---------------------------------------------------------------------------
def sweep_settings(quick: bool) -> DesignSettings:
    """The design problem of each start (small in quick mode)."""
    if quick:
        return DesignSettings(pieces_per_section=1, target_count=2, max_iter=12, initial_samples=15)
    return DesignSettings(pieces_per_section=2, target_count=4, max_iter=100, initial_samples=60)


def sweep_starts(count: int, seed: int) -> np.ndarray:
    """Random starting designs: Table 2 precurvatures and curved lengths scaled by U(0.7, 1.5)."""
    table2 = DesignProblem.table2_design_static()
    rng = np.random.default_rng(seed)
    return table2 * rng.uniform(0.7, 1.5, (count, table2.size))


def run_local(starts, settings: DesignSettings, workers: int = 2) -> list[dict]:
    """Every start in a local process pool (the starts run in parallel)."""
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(optimize_from, list(starts), [settings] * len(starts)))


def run_dask(starts, settings: DesignSettings, address: str | None = None, local_workers: int = 2) -> list[dict]:
    """Every start as a Dask task: on a ``LocalCluster`` (``address`` None) or on the scheduler at
    ``address``. Needs the ``cluster`` extra (``pip install -e ".[cluster]"``)."""
    from dask.distributed import Client, LocalCluster

    if address is None:
        with LocalCluster(n_workers=local_workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                return client.gather(client.map(optimize_from, list(starts), settings=settings, pure=False))
    with Client(address) as client:
        return client.gather(client.map(optimize_from, list(starts), settings=settings, pure=False))


def sweep_rows(results: list[dict], where: str) -> list[dict]:
    rows = []
    for k, r in enumerate(results):
        row = {"start": k, "where": where, "success": r["success"], "iterations": r["iterations"],
               "objective": r["objective"], "max_tip_error_mm": 1e3 * r["max_tip_error_m"],
               "min_stability_margin": r["min_stability_margin"]}
        for j, name in enumerate(("kappa1", "kappa2", "kappa3", "Lc1_mm", "Lc2_mm", "Lc3_mm")):
            row[f"start_{name}"] = r["start_design"][j]
            row[f"opt_{name}"] = r["design"][j]
        rows.append(row)
    return rows


def same_results(a: list[dict], b: list[dict]) -> bool:
    """True if two sweeps agree start by start (designs, objectives, iterations)."""
    return len(a) == len(b) and all(
        np.allclose(x["design"], y["design"], rtol=1e-9, atol=1e-12)
        and np.isclose(x["objective"], y["objective"], rtol=1e-9, atol=1e-12)
        and x["iterations"] == y["iterations"]
        for x, y in zip(a, b)
    )


def main(argv=None) -> dict:
    """Run both sweeps; returns a summary dict (also written as summary.json)."""
    args = parse_arguments(NAME, __doc__.splitlines()[0], argv, _arguments)
    samples = args.samples or (2000 if args.quick else 1_000_000)
    summary = {"quick": bool(args.quick), "environment": environment_note()}

    # 1. workspace
    start = time.perf_counter()
    Q = random_table2_actuations(samples, args.seed)
    sampling_time = time.perf_counter() - start
    solver, result, info = solve_workspace(Q, args.pieces, args.threads, not args.no_codegen, args.tip_load, args.order)
    check = args.check if args.check is not None else (20 if args.quick else 200)
    reference = args.reference_check if args.reference_check is not None else (0 if args.quick else 100)
    if result.method != "map" and check:
        info["check"] = check_one_by_one(solver, Q, result, check, args.seed, args.tip_load, reference)
    good = result.tip_position[result.converged]
    np.save(args.output / "workspace_tips.npy", good)
    print(f"wrote {args.output / 'workspace_tips.npy'}")
    robot = cc.presets.table2()
    insertion = (robot.tubes[0].length - Q[:, robot.n_tubes])[result.converged]
    plot_workspace(good, insertion, args.output / "workspace.png")
    print(f"wrote {args.output / 'workspace.png'}")
    model = solver if isinstance(solver, PCSModel) else solver.model
    example = model.solve(cc.Actuation.from_q(Q[0]), workspace_loads(args.tip_load))
    log_rerun(good, args.output / "workspace.rrd", example)
    print(f"wrote {args.output / 'workspace.rrd'}")
    workspace_row = workspace_summary(result, info, sampling_time, args.tip_load)
    load_note = f"tip load {args.tip_load:g} N" if args.tip_load else "unloaded"
    write_table([workspace_row], args.output / "workspace", title=f"Workspace of the Table 2 robot ({load_note})")
    summary["workspace"] = workspace_row

    # 2. design sweep
    settings = replace(sweep_settings(args.quick), seed=args.seed)
    starts = sweep_starts(args.starts or (2 if args.quick else 4), args.seed)
    start = time.perf_counter()
    local = run_local(starts, settings)
    local_time = time.perf_counter() - start
    rows = sweep_rows(local, "local processes")
    summary["sweep_local_time_s"] = local_time
    if args.dask_local is not None or args.dask_address is not None:
        start = time.perf_counter()
        remote = run_dask(starts, settings, address=args.dask_address, local_workers=args.dask_local or 2)
        summary["sweep_dask_time_s"] = time.perf_counter() - start
        summary["dask_where"] = args.dask_address or f"LocalCluster({args.dask_local} workers)"
        summary["dask_equals_local"] = same_results(local, remote)
        rows += sweep_rows(remote, "dask " + summary["dask_where"])
    write_table(rows, args.output / "design_sweep", title="Multi-start design sweep")
    best = min(local, key=lambda r: r["objective"])
    summary["sweep_best_objective"] = best["objective"]
    summary["sweep_best_design"] = best["design"].tolist()
    summary["sweep_results"] = [{k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in r.items()} for r in local]
    (args.output / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"wrote {args.output / 'summary.json'}; all outputs of this run are in {args.output.resolve()}")
    print(f"workspace: {workspace_row['converged']}/{workspace_row['configurations']} converged "
          f"({workspace_row['converged_percent']:.2f} %), {workspace_row['configurations_per_s']:.4g} configurations/s; "
          f"design sweep: best objective {best['objective']:.6g} of {len(local)} starts in {local_time:.3g} s")
    return summary


if __name__ == "__main__":
    main()
