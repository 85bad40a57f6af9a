"""The benchmark's Markdown table: the machine it ran on, one column per model, every time next to
its ratio to the column's baseline (one C residual evaluation, measured in the same run)."""

from __future__ import annotations

import os
import platform
import time

import casadi as ca

from .cases import BenchSettings

#: (row, kind): "time" cells are "<us> us (<ratio> x)"; the others are formatted as given.
ROWS = [
    ("unknowns", "{:d}"),
    ("derivative directions", "{:d}"),
    ("baseline", "time"),
    ("C warm step, carried J", "time"),
    ("C warm step converged", "{}"),
    ("C warm step stages 0/1/2", "{}"),
    ("Python warm step (WarmStepper)", "time"),
    ("Python warm step converged", "{}"),
    ("Python vs C warm step tip [um]", "{:.1e}"),
    ("C solve_tip, warm", "time"),
    ("GeneratedModel.solve, warm (ctypes)", "time"),
    ("model.solve, warm (default backend)", "time"),
    ("model.solve, default backend", "{}"),
    ("model.solve default backend converged", "{}"),
    ("model.solve warm / C warm step", "{:.2f}x"),
    ("model.solve warm - WarmStepper.step [us]", "{}"),
    ("Python only: WarmStepper.step / model.solve warm [us]", "{}"),
    ("model.solve, warm (VM)", "time"),
    ("model.solve, warm converged", "{}"),
    ("warm step vs model.solve tip [um]", "{:.1e}"),
    ("C cold", "time"),
    ("C cold converged", "{}"),
    ("vector batch, per configuration", "time"),
    ("vector batch [configurations/s]", "{:.0f}"),
    ("vector batch converged", "{}"),
    ("vector batch stages 0/1/2/cold", "{}"),
    ("vector batch ordering [s]", "{:.2f}"),
    ("tip error vs Cosserat-160 [um]", "{:.3g}"),
    ("C size [KB]", "{:.0f}"),
    ("compile [s]", "{:.1f}"),
    ("C size, with batch chain [KB]", "{:.0f}"),
    ("compile, with batch chain [s]", "{:.1f}"),
]

LABELS = {"baseline": "one C residual evaluation (baseline, `<name>_graph`)"}

NOTES = [
    "How to read the rows:",
    "",
    "- Every time is a median of one run in microseconds, followed by its ratio to the column's "
    "baseline, one call of `<name>_graph` at a converged z in the C harness (the residual, tip pose and "
    "state matrix: the floor of any step that checks its own residual), measured in the same run. "
    "Compare ratios, not absolute times, between machines or runs.",
    "- *C warm step, carried J*: `<name>_warm_step` in the C harness given the previous call's z and "
    "shooting Jacobian J (J = 0 at the first record); stage 0 = chord steps with the carried J, 1 = a "
    "fresh Jacobian then chord steps, 2 = the full solve. *Python warm step*: the same calls from Python "
    "(`GeneratedModel.stepper`, ctypes, z and J carried in C buffers), timed per call.",
    "- *C solve_tip, warm*: the full generated solve (fast_newton, a Jacobian per iteration) from the "
    "previous z; *GeneratedModel.solve*: the full solve from Python returning a `Solution` (ctypes); "
    "*model.solve*: the solve Function in CasADi's virtual machine (the generated policy, not compiled), warm.",
    "- *model.solve, warm (default backend)*: `model.solve(actuation, loads, guess=previous.unknowns)` "
    "through the backend `CTR_CASADI_BACKEND` chooses (auto: compiled; `ctr_casadi.codegen.backend`), "
    "i.e. one `WarmStepper` step carrying J plus the input checks and a lazy `Solution`; timed per call "
    "over `repeats` passes of the path, interleaved with passes of `WarmStepper.step` alone. Its ratio "
    "to the C warm step and the difference of the two Python medians (the Python overhead) are in the "
    "next rows; *Python only*: the thread CPU time of each with the foreign call replaced by a no-op "
    "(the Python cost alone, which neither the C time nor other processes blur).",
    "- *C cold*: `<name>_solve_tip` from the default guess at every `cold_every`-th path configuration "
    "(fast_newton, the load ramp when the cold-start policy asks for it).",
    "- *vector batch*: `solve_batch` under the workspace sweep's load (0.02 N along -y on the innermost "
    "tube's tip), on `batch_size` configurations from the middle of the Hilbert order of `batch_density` "
    "random Table 2 configurations (alpha in [-pi, pi], the studies' exposed-length ranges), so neighbours "
    "are as far apart as in a sweep of `batch_density`: weighted Hilbert order, the chained warm step "
    "(`<name>_batch_chain`), one chunk per thread, misses re-solved cold; wall time of the solves per "
    "configuration (ordering reported apart).",
    "- *0 slots*: the model built with `point_force_slots=0` (the loads are tip forces only); the default "
    "2 slots add 2 zero-length segments.",
]


def machine() -> dict:
    """CPU model, logical cores, load average (1, 5, 15 min) and platform of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"cpu": cpu, "cores": os.cpu_count(), "load": load, "platform": platform.platform()}


def _cell(row: dict, key: str, kind: str) -> str:
    value = row.get(key)
    if value is None:
        return "n/a"
    if kind == "time":
        return f"{value:.1f} us ({value / row['baseline']:.1f}x)"
    return kind.format(value)


def markdown_table(rows: list[dict], settings: BenchSettings, host: dict, loads_note: str) -> str:
    """The results as Markdown (metrics as rows, models as columns) with the machine in the header."""
    load = ", ".join(f"{v:.2f}" for v in host["load"])
    lines = [
        "# Benchmark",
        "",
        f"`python -m ctr_casadi.bench`, {time.strftime('%Y-%m-%d')}, casadi {ca.__version__}. Machine: "
        f"{host['cpu']}, {host['cores']} logical cores, load average {load} (1/5/15 min) at the start, "
        f"{host['platform']}.",
        "",
        f"Table 2 robot, {loads_note}; warm path of {settings.path_steps} steps (alpha_i += 0.01 rad, "
        f"beta_i -= 0.05 mm per step), C harness repeated {settings.repeats}x; cold solves at every "
        f"{settings.cold_every}th path configuration; vector batch of {settings.batch_size} configurations "
        f"at the density of {settings.batch_density} on {settings.threads} threads, 0.02 N tip load. "
        "Tolerance max|residual| <= 1e-9 everywhere.",
        "",
        "| metric | " + " | ".join(r["model"] for r in rows) + " |",
        "|---|" + "---|" * len(rows),
    ]
    for key, kind in ROWS:
        lines.append(f"| {LABELS.get(key, key)} | " + " | ".join(_cell(r, key, kind) for r in rows) + " |")
    lines += ["", *NOTES, ""]
    return "\n".join(lines)
