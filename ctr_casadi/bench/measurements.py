"""The measurements of one model column. Every time is a median of one run [us]; the table
divides each by the column's baseline, one C residual evaluation measured in the same run.
``model.solve`` runs in the VM where a row says so (``codegen.backend.using("vm")``), else through
the default backend, served from the column's library (``backend.use_library``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..apps.batch import solve_batch
from ..codegen import GeneratedModel, backend, generate, with_batch_chain
from ..description.loads import Loads
from ..description.robot import Actuation
from ..models.base import ShapeModel
from .cases import BATCH_LOADS, BenchSettings, codegen_directions
from .harness import records, run_harness


@dataclass
class ModelRun:
    """What the measurements of one column share."""

    label: str
    model: ShapeModel
    generated: GeneratedModel
    settings: BenchSettings
    harness: Path
    path: list[Actuation]
    loads: Loads
    inputs: list[dict] = field(default_factory=list)
    """Per path step: q, w, p (the encoded actuation, loads and design)."""
    roots: list[np.ndarray] = field(default_factory=list)
    """Per path step: the unknowns of the warm ``model.solve`` path (the reference roots)."""

    def record(self, k: int, **values) -> dict:
        return {**self.inputs[k], **values}


def _median_us(times) -> float:
    return float(np.median(times) * 1e6)


def vm_rows(run: ModelRun) -> dict:
    """``model.solve`` (CasADi VM, Newton + continuation) warm along the path; fills the roots."""
    model = run.model
    run.inputs = [dict(zip("qwp", model.encode(a, run.loads))) for a in run.path]
    with backend.using("vm"):
        solution = first = model.solve(run.path[0], run.loads)
        run.roots, times, converged = [solution.unknowns], [], 0
        for actuation in run.path[1:]:
            start = time.perf_counter()
            solution = model.solve(actuation, run.loads, guess=solution.unknowns)
            times.append(time.perf_counter() - start)
            converged += solution.converged
            run.roots.append(solution.unknowns)
    return {"model.solve, warm (VM)": _median_us(times), "model.solve, warm converged": f"{converged}/{len(times)}",
            "_first_tip": first.tip_position}


def baseline_row(run: ModelRun) -> dict:
    """The baseline: ``<name>_graph`` at a converged z in the C harness (one residual, tip and
    state evaluation: the floor of any step that checks its own residual)."""
    calls = max(run.settings.baseline_calls, len(run.roots))
    rows = [run.record(k % len(run.roots), z=run.roots[k % len(run.roots)]) for k in range(calls)]
    stats, _ = run_harness(run.harness, run.generated, "graph", records(run.generated, "graph", rows), "fixed",
                           run.settings.repeats)
    return {"baseline": stats["median_us"]}


def c_rows(run: ModelRun) -> dict:
    """C harness: the warm step carrying z and J, ``solve_tip`` warm, ``solve_tip`` cold."""
    generated, model, settings = run.generated, run.model, run.settings
    n_z, steps = model.n_unknowns, len(run.path)
    zeros = np.zeros(n_z)
    step_rows = [run.record(k, z0=run.roots[0] if k == 0 else zeros, J0=np.zeros((n_z, n_z))) for k in range(steps)]
    stats, out = run_harness(run.harness, generated, "warm_step", records(generated, "warm_step", step_rows), "carry",
                             settings.repeats)
    stages = out["stage"][1:, 0].astype(int)
    python_tips = np.array([np.asarray(model.graph(z, *run.inputs[k].values())[1]).ravel() for k, z in enumerate(run.roots)])
    row = {"C warm step, carried J": stats["median_us"], "C warm step converged": f"{stats['converged']}/{steps}",
           "C warm step stages 0/1/2": "/".join(str(int((stages == s).sum())) for s in range(3)),
           "warm step vs model.solve tip [um]": float(np.abs(out["tip_position"] - python_tips).max() * 1e6),
           "_warm_step_tips": out["tip_position"]}
    solve_rows = [run.record(k, z0=run.roots[0] if k == 0 else zeros, cold_start=0.0) for k in range(steps)]
    stats, _ = run_harness(run.harness, generated, "solve_tip", records(generated, "solve_tip", solve_rows), "warm",
                           settings.repeats)
    row["C solve_tip, warm"] = stats["median_us"]
    cold = [run.record(k, z0=model.default_guess(*run.inputs[k].values()), cold_start=1.0)
            for k in range(0, steps, settings.cold_every)]
    stats, _ = run_harness(run.harness, generated, "solve_tip", records(generated, "solve_tip", cold), "cold",
                           settings.repeats)
    row.update({"C cold": stats["median_us"], "C cold converged": f"{stats['converged']}/{len(cold)}"})
    return row


def python_compiled_rows(run: ModelRun, warm_step_tips: np.ndarray) -> dict:
    """From Python through ctypes: the ``WarmStepper`` along the path, and the full
    ``GeneratedModel.solve`` (a ``Solution``) warm-started from the previous step."""
    generated = run.generated
    stepper = generated.stepper(run.loads, guess=run.roots[0])
    times, tips, converged = [], [warm_step_tips[0]], 0
    for k in range(1, len(run.path)):
        q = run.inputs[k]["q"]
        start = time.perf_counter()
        step = stepper.step(q)
        times.append(time.perf_counter() - start)
        converged += step.converged
        tips.append(step.tip_position.copy())
    row = {"Python warm step (WarmStepper)": _median_us(times),
           "Python warm step converged": f"{converged}/{len(times)}",
           "Python vs C warm step tip [um]": float(np.abs(np.array(tips) - warm_step_tips).max() * 1e6)}
    times, guess = [], run.roots[0]
    for actuation in run.path[1:]:
        start = time.perf_counter()
        solution = generated.solve(actuation, run.loads, guess=guess)
        times.append(time.perf_counter() - start)
        guess = solution.unknowns
    row["GeneratedModel.solve, warm (ctypes)"] = _median_us(times)
    return row


def _timed_pass(call, items) -> tuple[list, list]:
    """(wall, thread CPU) seconds of ``call(item)`` for each item."""
    wall, cpu = [], []
    for item in items:
        start, start_cpu = time.perf_counter(), time.thread_time()
        call(item)
        cpu.append(time.thread_time() - start_cpu)
        wall.append(time.perf_counter() - start)
    return wall, cpu


def default_backend_rows(run: ModelRun, c_warm_step_us: float) -> dict:
    """``model.solve(actuation, loads, guess=previous.unknowns)`` along the path through the
    default backend (``codegen.backend``: compiled, the model served from the benchmark's library),
    and the ``WarmStepper`` alone, interleaved path by path ``repeats`` times: the ratio to the C
    warm step and the Python overhead per call (the difference of the medians, wall clock and the
    thread's CPU time, which other processes on the machine disturb less)."""
    model, generated, loads = run.model, run.generated, run.loads
    times = {"solve": ([], []), "step": ([], [])}
    solutions = []
    for _ in range(run.settings.repeats):
        stepper = generated.stepper(loads, guess=run.roots[0])
        for kept, new in zip(times["step"], _timed_pass(stepper.step, [inputs["q"] for inputs in run.inputs[1:]])):
            kept.extend(new)
        solutions[:] = [model.solve(run.path[0], loads, guess=run.roots[0])]

        def warm(actuation):
            solutions.append(model.solve(actuation, loads, guess=solutions[-1].unknowns))

        for kept, new in zip(times["solve"], _timed_pass(warm, run.path[1:])):
            kept.extend(new)
    (solve_us, solve_cpu), (step_us, step_cpu) = ([_median_us(t) for t in times[k]] for k in ("solve", "step"))
    converged = sum(s.converged for s in solutions[1:])
    row = {"model.solve, warm (default backend)": solve_us, "model.solve, default backend": backend.effective_backend(),
           "model.solve default backend converged": f"{converged}/{len(solutions) - 1} (last pass)",
           "model.solve warm / C warm step": solve_us / c_warm_step_us,
           "model.solve warm - WarmStepper.step [us]": f"{solve_us - step_us:.1f} wall / {solve_cpu - step_cpu:.1f} CPU"}
    row["Python only: WarmStepper.step / model.solve warm [us]"] = (
        "{:.1f} / {:.1f} CPU".format(*python_only(run)) if backend.effective_backend() == "c"
        else "(not measured: model.solve runs in the VM)")
    return row


def python_only(run: ModelRun, calls: int = 20000) -> tuple[float, float]:
    """Thread CPU medians [us] of ``WarmStepper.step`` and of warm ``model.solve`` (default
    backend) with the foreign call replaced by a no-op: their Python cost alone, which the C time
    and other processes do not blur. Both output sets hold converged steps first (two real
    steps), so every stubbed call reads a converged result."""
    model, loads, actuation = run.model, run.loads, run.path[1]
    solution = model.solve(actuation, loads, guess=run.roots[1])
    solution = model.solve(actuation, loads, guess=solution.unknowns)
    stepper = model.__dict__["_compiled_backend"].stepper()[0]
    foreign, q = stepper._eval, run.inputs[1]["q"]
    stepper._eval = lambda *args: 0  # instrumentation: the C call skipped
    try:
        steps = _timed_pass(lambda _: stepper.step(q), range(calls))[1]
        solves = [solution]
        solve_cpu = _timed_pass(lambda _: solves.append(model.solve(actuation, loads, guess=solves.pop().unknowns)),
                                range(calls))[1]
    finally:
        stepper._eval = foreign
    return _median_us(steps), _median_us(solve_cpu)


def batch_rows(run: ModelRun, Q: np.ndarray) -> dict:
    """The vector batch (``solve_batch``: neighbour order, chained warm step, threads) on the
    configurations Q under ``BATCH_LOADS``; also builds (or finds) the library with the chain."""
    chained = with_batch_chain(run.generated)
    result = solve_batch(chained, Q, BATCH_LOADS, threads=run.settings.threads)
    stages = np.bincount(result.stage + 1, minlength=5)[1:]
    return {
        "vector batch, per configuration": 1e6 * result.solve_time_s / len(result),
        "vector batch [configurations/s]": len(result) / result.solve_time_s,
        "vector batch converged": f"{int(result.converged.sum())}/{len(result)}",
        "vector batch stages 0/1/2/cold": "/".join(str(int(n)) for n in stages),
        "vector batch ordering [s]": result.timings["ordering_s"],
        "C size, with batch chain [KB]": chained.c_size_bytes / 1024,
        "compile, with batch chain [s]": chained.compile_time_s,
    }


def bench_model(label: str, model: ShapeModel, settings: BenchSettings, harness: Path, build_dir: Path,
                path: list[Actuation], loads: Loads, reference_tip: np.ndarray, batch: np.ndarray) -> dict:
    """Every row of one model column (a dict of table cells; times in us)."""
    directions = codegen_directions(label)
    generated = generate(model, out_dir=build_dir, derivative_directions=directions)
    backend.use_library(model, generated)  # model.solve's compiled backend runs this library
    run = ModelRun(label, model, generated, settings, harness, path, loads)
    row = {"model": label, "unknowns": model.n_unknowns, "derivative directions": directions,
           "C size [KB]": generated.c_size_bytes / 1024, "compile [s]": generated.compile_time_s}
    row.update(vm_rows(run))
    row["tip error vs Cosserat-160 [um]"] = float(np.linalg.norm(row.pop("_first_tip") - reference_tip) * 1e6)
    row.update(baseline_row(run))
    row.update(c_rows(run))
    row.update(python_compiled_rows(run, row.pop("_warm_step_tips")))
    row.update(default_backend_rows(run, row["C warm step, carried J"]))
    row.update(batch_rows(run, batch))
    return row
