"""Benchmark of the solves: Python, through ``casadi.external``, and in a pure C harness.

    python -m ctr_casadi.bench [--output docs/benchmark.md] [--steps 200] [--repeats 5] [--quick]

For PCS order 1 and 2 (5 and 10 pieces per section) and Cosserat (40 RK4 steps per segment) on
the Table 2 robot under the Table 3 tip forces, it measures microseconds per solve

* cold: from the model's default guess, at every 10th configuration of the path;
* warm: along a path of ``--steps`` actuations (every alpha_i += 0.01 rad and every
  beta_i -= 0.05 mm per step), each solve warm-started from the previous step's unknowns;

in Python (``model.solve``: CasADi virtual machine, Newton + continuation), through
``casadi.external`` (the generated ``<name>_solve_tip`` called from Python, and the full
``GeneratedModel.solve`` returning a ``Solution``), and in the C harness
(``examples/c/bench_harness.c``, dlopen + CLOCK_MONOTONIC per call, median over ``--repeats``
runs of the path), both with the design vector as an input and embedded as constants. Every
generated solve uses the same tolerance as the Python solver (max-abs residual 1e-9). It also
reports batch throughput (``solve_batch``, ``Function.map`` over 2 threads, warm guesses from
the neighbouring path step), the generated C size and compile time, and the tip error of each
model against a fine Cosserat reference (160 steps per segment) at the path's first
configuration. Timings are medians of one run of this script on this machine; they are not
asserted anywhere.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..apps.batch import solve_batch
from ..codegen import CodegenSettings, default_build_dir, generate
from ..description import presets
from ..description.robot import Actuation
from ..models.cosserat import CosseratModel
from ..models.pcs import PCSModel

HARNESS_SOURCE = Path(__file__).resolve().parents[2] / "examples" / "c" / "bench_harness.c"


@dataclass(frozen=True)
class BenchSettings:
    """What the benchmark runs."""

    path_steps: int = 200
    """Actuation steps of the warm path."""
    repeats: int = 5
    """Repetitions of the path in the C harness (the median is over all calls)."""
    cold_every: int = 10
    """Cold solves at every this-many-th configuration of the path."""
    batch_size: int = 4000
    """Configurations per batch (the path, repeated)."""
    threads: int = 2
    """Threads of the batch map."""
    include_pcs: bool = True
    """Benchmark the PCS models (needs ctr_casadi.pcs)."""
    include_cosserat: bool = True
    """Benchmark the Cosserat model with 40 steps per segment."""
    derivative_directions: dict | None = None
    """Per-model override of ``CodegenSettings.derivative_directions`` ({label prefix: value})."""


def model_cases(settings: BenchSettings):
    """(label, constructor) of every benchmarked model, on the Table 2 robot."""
    cases = []
    if settings.include_pcs:
        for order in (1, 2):
            for pieces in (5, 10):
                cases.append((f"PCS o{order}, {pieces} pcs", lambda r, o=order, n=pieces: PCSModel(r, pieces_per_section=n, order=o)))
        # The controller case: Table 3 has tip forces only, so no point-force slots (the default 2
        # slots add 2 zero-length segments, i.e. 10 of 40 pieces at 5 pieces per section).
        cases.append(("PCS o2, 5 pcs, 0 slots", lambda r: PCSModel(r, pieces_per_section=5, order=2, point_force_slots=0)))
    if settings.include_cosserat:
        cases.append(("Cosserat, 40 steps", lambda r: CosseratModel(r, steps_per_segment=40)))
        cases.append(("Cosserat, 40 steps, 0 slots", lambda r: CosseratModel(r, steps_per_segment=40, point_force_slots=0)))
        # RK4 is 4th order: 12 steps per segment already reach 1 um tip accuracy here
        # (0.5 um against 160 steps on the demo configuration) at 0.3x the cost of 40.
        cases.append(("Cosserat, 12 steps, 0 slots", lambda r: CosseratModel(r, steps_per_segment=12, point_force_slots=0)))
    return cases


#: Forward directions per derivative call, per model family, chosen by measurement (see the
#: notes in docs/benchmark.md): PCS Jacobians are fastest with all directions at once; for
#: Cosserat 2 at a time is slightly faster and keeps the C under 2 MB.
DERIVATIVE_DIRECTIONS = {"PCS": 64, "Cosserat": 2}
#: Chord steps of the chord-Newton variant (fewer often miss the tolerance and fall back).
CHORD_ITERATIONS = 6


def codegen_directions(label: str, settings: BenchSettings) -> int:
    table = {**DERIVATIVE_DIRECTIONS, **(settings.derivative_directions or {})}
    for prefix, value in table.items():
        if label.startswith(prefix):
            return int(value)
    return CodegenSettings().derivative_directions


def actuation_path(steps: int) -> list[Actuation]:
    """Start (0, 0.4, 0.8) rad, (120, 70, 60) mm; per step alpha_i += 0.01 rad, beta_i -= 0.05 mm."""
    return [
        Actuation(alpha=tuple(a + 0.01 * k for a in (0.0, 0.4, 0.8)), beta=tuple(b - 5e-5 * k for b in (0.12, 0.07, 0.06)))
        for k in range(steps)
    ]


def _median_us(times) -> float:
    return float(np.median(times) * 1e6)


def _compile_harness(build_dir: Path) -> Path:
    build_dir.mkdir(parents=True, exist_ok=True)
    executable = build_dir / "bench_harness"
    subprocess.run(["gcc", "-O2", str(HARNESS_SOURCE), "-o", str(executable), "-ldl", "-lm"], check=True)
    return executable


def _run_harness(harness: Path, generated, role: str, records, mode: str, repeats: int, n_out: int,
                 clock: str = "wall"):
    with tempfile.TemporaryDirectory() as tmp:
        source, target = Path(tmp) / "in.bin", Path(tmp) / "out.bin"
        np.concatenate([[len(records)], np.concatenate(records)]).astype(np.float64).tofile(source)
        done = subprocess.run(
            [str(harness), str(generated.library), generated.function_names[role], mode, str(source), str(target),
             str(repeats), clock],
            capture_output=True, text=True, check=True,
        )
        outputs = np.fromfile(target, dtype=np.float64).reshape(len(records), n_out)
    return json.loads(done.stdout), outputs


def bench_model(label, model, path, loads, reference_tip, settings: BenchSettings, harness: Path, build_dir: Path) -> dict:
    """All measurements of one model (a dict of table cells)."""
    row = {"model": label, "unknowns": model.n_unknowns}
    q_w_p = [model.encode(a, loads) for a in path]
    cold_index = list(range(0, len(path), settings.cold_every))

    # Python (virtual machine).
    first = model.solve(path[0], loads)
    row["tip error vs Cosserat-160 [um]"] = float(np.linalg.norm(first.tip_position - reference_tip) * 1e6)
    times, chain, solution, ok = [], [first.unknowns], first, True
    for actuation in path[1:]:
        start = time.perf_counter()
        solution = model.solve(actuation, loads, guess=solution.unknowns)
        times.append(time.perf_counter() - start)
        ok &= solution.converged
        chain.append(solution.unknowns)
    row["Python warm [us]"] = _median_us(times)
    row["Python warm converged"] = ok
    times, converged = [], 0
    for k in cold_index:
        start = time.perf_counter()
        cold = model.solve(path[k], loads)
        times.append(time.perf_counter() - start)
        converged += cold.converged
    row["Python cold [us]"] = _median_us(times)
    row["Python cold converged"] = f"{converged}/{len(cold_index)}"

    for specialize in (False, True):
        directions = codegen_directions(label, settings)
        generated = generate(model, out_dir=build_dir, specialize=specialize, derivative_directions=directions)
        row["derivative directions"] = directions
        suffix = " (p embedded)" if specialize else ""
        if not specialize:
            row["C size [KB]"] = generated.c_size_bytes / 1024
            row["compile [s]"] = generated.compile_time_s
        else:
            row["C size, p embedded [KB]"] = generated.c_size_bytes / 1024
        solve_tip = generated.function("solve_tip")
        n_out = sum(solve_tip.nnz_out(k) for k in range(solve_tip.n_out()))

        def arguments(k, z):
            q, w, p = q_w_p[k]
            return [q, w, z] if specialize else [q, w, p, z]

        if not specialize:
            # Through casadi.external from Python: the raw Function call, then the full Solution.
            times, z, ok = [], chain[0], True
            for k in range(1, len(path)):
                args = arguments(k, z)
                start = time.perf_counter()
                out = solve_tip.call(args)
                times.append(time.perf_counter() - start)
                z = np.asarray(out[0]).ravel()
                ok &= float(out[4]) > 0.5
            row["external warm [us]"] = _median_us(times)
            times, converged = [], 0
            for k in cold_index:
                start = time.perf_counter()
                out = solve_tip.call(arguments(k, model.default_guess(*q_w_p[k])))
                times.append(time.perf_counter() - start)
                converged += float(out[4]) > 0.5
            row["external cold [us]"] = _median_us(times)
            row["external cold converged"] = f"{converged}/{len(cold_index)}"
            times, solution = [], first
            for actuation in path[1:]:
                start = time.perf_counter()
                solution = generated.solve(actuation, loads, guess=solution.unknowns)
                times.append(time.perf_counter() - start)
            row["GeneratedModel.solve warm [us]"] = _median_us(times)

        # Pure C harness. Records are (q, w, [p,] z0); warm replaces z0 by the previous z.
        records = [np.concatenate(arguments(k, chain[0] if k == 0 else np.zeros(model.n_unknowns))) for k in range(len(path))]
        stats, outputs = _run_harness(harness, generated, "solve_tip", records, "warm", settings.repeats, n_out)
        row["C warm [us]" + suffix] = stats["median_us"]
        row["C warm converged" + suffix] = f"{stats['converged']}/{stats['records']}"
        if not specialize:
            # The C chain must follow the Python chain (same tolerance, same roots).
            c_tips = outputs[:, model.n_unknowns : model.n_unknowns + 3]
            python_tips = np.array([
                np.asarray(model.graph(z, *q_w_p[k])[1]).ravel() for k, z in enumerate(chain)
            ])
            row["C vs Python warm tip [um]"] = float(np.abs(c_tips - python_tips).max() * 1e6)
            cold_records = [np.concatenate(arguments(k, model.default_guess(*q_w_p[k]))) for k in cold_index]
            stats, _ = _run_harness(harness, generated, "solve_tip", cold_records, "cold", settings.repeats, n_out)
            row["C cold [us]"] = stats["median_us"]
            row["C cold converged"] = f"{stats['converged']}/{stats['records']}"
            jacobians = generated.function("jacobians")
            jac_records = [np.concatenate(arguments(k, chain[k])) for k in range(len(path))]
            stats, _ = _run_harness(harness, generated, "jacobians", jac_records, "fixed", settings.repeats,
                                    sum(jacobians.nnz_out(k) for k in range(jacobians.n_out())))
            row["C tip Jacobians [us]"] = stats["median_us"]

            # The warm step carrying the shooting Jacobian (codegen.warm_step_function): J0 = 0 at
            # the first record, then each call gets the previous call's z and J ("carry"), or a
            # z extrapolated from the two previous calls ("carry2").
            warm_step = generated.function("warm_step")
            n_z = model.n_unknowns
            step_records = [np.concatenate([*arguments(k, chain[0] if k == 0 else np.zeros(n_z)), np.zeros(n_z * n_z)])
                            for k in range(len(path))]
            step_out = sum(warm_step.nnz_out(k) for k in range(warm_step.n_out()))
            offsets = np.cumsum([0] + [warm_step.nnz_out(k) for k in range(warm_step.n_out())])
            stage_column = offsets[warm_step.name_out().index("stage")]
            for mode, label_mode in (("carry", "C warm step, carried J"), ("carry2", "C warm step, carried J + extrapolated z")):
                stats, outputs = _run_harness(harness, generated, "warm_step", step_records, mode, settings.repeats, step_out)
                row[label_mode + " [us]"] = stats["median_us"]
                row[label_mode + " converged"] = f"{stats['converged']}/{stats['records']}"
                stages = outputs[1:, stage_column].astype(int)
                row[label_mode + " stages 0/1/2"] = "/".join(str(int((stages == s).sum())) for s in range(3))
                if mode == "carry":
                    row["warm step vs Python warm tip [um]"] = float(
                        np.abs(outputs[:, n_z : n_z + 3] - python_tips).max() * 1e6)
            # One graph evaluation at a converged z (the floor of any warm step that checks its
            # residual): the warm step's first record, J0 = 0 but z0 already the root.
            stats, _ = _run_harness(harness, generated, "warm_step", step_records[:1] * 50, "cold", settings.repeats, step_out)
            row["C one residual + tip evaluation [us]"] = stats["median_us"]

            # The same warm path with the chord-Newton first attempt (CodegenSettings.chord_iterations).
            chord = generate(model, out_dir=build_dir, derivative_directions=directions,
                             chord_iterations=CHORD_ITERATIONS, with_jacobians=False, with_warm_step=False)
            stats, outputs = _run_harness(harness, chord, "solve_tip", records, "warm", settings.repeats, n_out)
            row[f"C warm, chord {CHORD_ITERATIONS} [us]"] = stats["median_us"]
            row[f"C warm, chord {CHORD_ITERATIONS} converged"] = f"{stats['converged']}/{stats['records']}"
            c_tips = outputs[:, model.n_unknowns : model.n_unknowns + 3]
            row["chord vs Python warm tip [um]"] = float(np.abs(c_tips - python_tips).max() * 1e6)

            # Batch: the path repeated, each configuration guessed from its path neighbour.
            reps = max(1, settings.batch_size // len(path))
            actuations = path * reps
            guesses = np.array([chain[max(k - 1, 0)] for k in range(len(path))] * reps)
            solve_batch(generated, actuations[:16], loads, guesses=guesses[:16], threads=settings.threads)  # warm-up
            result = solve_batch(generated, actuations, loads, guesses=guesses, threads=settings.threads)
            row["batch [solves/s]"] = len(actuations) / result.solve_time_s
            row["batch converged"] = f"{int(result.converged.sum())}/{len(actuations)}"
    return row


ROWS = [
    ("unknowns", "{:d}"),
    ("derivative directions", "{:d}"),
    ("Python cold [us]", "{:.0f}"),
    ("Python cold converged", "{}"),
    ("Python warm [us]", "{:.0f}"),
    ("external cold [us]", "{:.1f}"),
    ("external cold converged", "{}"),
    ("external warm [us]", "{:.1f}"),
    ("GeneratedModel.solve warm [us]", "{:.1f}"),
    ("C cold [us]", "{:.1f}"),
    ("C cold converged", "{}"),
    ("C warm [us]", "{:.1f}"),
    ("C warm converged", "{}"),
    ("C warm [us] (p embedded)", "{:.1f}"),
    ("C vs Python warm tip [um]", "{:.1e}"),
    ("C warm, chord 6 [us]", "{:.1f}"),
    ("C warm, chord 6 converged", "{}"),
    ("chord vs Python warm tip [um]", "{:.1e}"),
    ("C warm step, carried J [us]", "{:.1f}"),
    ("C warm step, carried J converged", "{}"),
    ("C warm step, carried J stages 0/1/2", "{}"),
    ("C warm step, carried J + extrapolated z [us]", "{:.1f}"),
    ("C warm step, carried J + extrapolated z converged", "{}"),
    ("C warm step, carried J + extrapolated z stages 0/1/2", "{}"),
    ("warm step vs Python warm tip [um]", "{:.1e}"),
    ("C one residual + tip evaluation [us]", "{:.1f}"),
    ("C tip Jacobians [us]", "{:.1f}"),
    ("batch [solves/s]", "{:.0f}"),
    ("batch converged", "{}"),
    ("C size [KB]", "{:.0f}"),
    ("C size, p embedded [KB]", "{:.0f}"),
    ("compile [s]", "{:.1f}"),
    ("tip error vs Cosserat-160 [um]", "{:.3g}"),
]


NOTES = [
    "Notes (how to read the rows):",
    "",
    "- *C warm*: `<name>_solve_tip` warm-started from the previous z (fast_newton: a Jacobian per "
    "iteration). *C warm step, carried J*: `<name>_warm_step` given the previous call's z and "
    "shooting Jacobian J (J0 = 0 at the first record); stage 0 = Broyden-updated chord steps with the "
    "carried J, 1 = a fresh Jacobian at z0 then chord steps, 2 = the full solve. *+ extrapolated z*: "
    "the same with z0 = 2 z_(k-1) - z_(k-2) (a predictor a controller on a smooth path can use).",
    "- *C one residual + tip evaluation*: the warm step at an already converged z (one graph call): the "
    "floor of any step that checks its own residual.",
    "- *0 slots*: the model built with `point_force_slots=0` (Table 3 has tip forces only); the default "
    "2 slots add 2 zero-length segments (PCS: 40 instead of 30 pieces at 5 per section).",
    "- Timings are wall-clock medians of one run; other processes on the 2 cores inflate them (the batch "
    "most), so compare rows within one run.",
]


def markdown_table(rows: list[dict], settings: BenchSettings) -> str:
    """The results as a Markdown table (metrics as rows, models as columns)."""
    lines = [
        "# Benchmark",
        "",
        f"`python -m ctr_casadi.bench` on {platform.machine()} / {platform.processor() or 'cpu'}, "
        f"casadi {ca.__version__}, {time.strftime('%Y-%m-%d')}. Table 2 robot, Table 3 tip forces, "
        f"warm path of {settings.path_steps} steps (alpha_i += 0.01 rad, beta_i -= 0.05 mm per step), "
        f"cold = default guess at every {settings.cold_every}th path configuration. Medians of one run; "
        "tolerance max|residual| <= 1e-9 everywhere.",
        "",
        "| metric | " + " | ".join(r["model"] for r in rows) + " |",
        "|---|" + "---|" * len(rows),
    ]
    for key, fmt in ROWS:
        cells = []
        for r in rows:
            value = r.get(key)
            cells.append("n/a" if value is None else fmt.format(value))
        lines.append(f"| {key} | " + " | ".join(cells) + " |")
    lines += ["", *NOTES, ""]
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description="Benchmark the CTR solves (Python, casadi.external, C).")
    parser.add_argument("--output", type=Path, default=None,
                        help="Markdown file to write (default docs/benchmark.md; none for --quick)")
    parser.add_argument("--steps", type=int, default=200, help="warm path steps")
    parser.add_argument("--repeats", type=int, default=5, help="C harness repetitions of the path")
    parser.add_argument("--build-dir", type=Path, default=None, help="where generated libraries are cached")
    parser.add_argument("--quick", action="store_true", help="PCS order 2, 5 pieces only (a smoke run)")
    parser.add_argument("--directions", type=int, default=None, help="derivative directions for every model")
    args = parser.parse_args(argv)
    if args.steps < 2 or args.repeats < 1:
        raise ValueError("--steps must be >= 2 and --repeats >= 1")
    overrides = None if args.directions is None else {"PCS": args.directions, "Cosserat": args.directions}
    settings = BenchSettings(path_steps=args.steps, repeats=args.repeats, derivative_directions=overrides)
    build_dir = args.build_dir or default_build_dir()
    harness = _compile_harness(build_dir)
    robot, loads = presets.table2(), presets.table3_loads()
    path = actuation_path(settings.path_steps)
    reference_tip = CosseratModel(robot, steps_per_segment=160).solve(path[0], loads).tip_position
    cases = model_cases(settings)
    if args.quick:
        cases = [c for c in cases if c[0] == "PCS o2, 5 pcs, 0 slots"] or cases[:1]
    rows = []
    for label, build in cases:
        print(f"benchmarking {label} ...", flush=True)
        rows.append(bench_model(label, build(robot), path, loads, reference_tip, settings, harness, build_dir))
    table = markdown_table(rows, settings)
    print(table)
    # A --quick smoke run must not overwrite the committed full table.
    output = args.output if args.output is not None else (None if args.quick else Path("docs") / "benchmark.md")
    if output is not None:
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(table)
        print(f"written to {output}")


if __name__ == "__main__":
    main()
