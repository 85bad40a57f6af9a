"""Benchmark of the solves, every time next to its ratio to one C residual evaluation.

    python -m ctr_casadi.bench [--quick] [--models LABEL ...] [--steps 200] [--repeats 5]
        [--batch 4000] [--batch-density 1000000] [--tail-steps 100000] [--build-dir DIR] [--output FILE]
        [--write-docs]

For each model (a column; ``cases.MODEL_CASES``) on the Table 2 robot under the Table 3 tip
forces it measures, in one run (``measurements``): the baseline (one call of the generated graph
in the pure C harness, ``harness``), the C warm step carrying z and J, the same step from Python
(``WarmStepper``, ctypes), the full generated solve warm in C and from Python
(``GeneratedModel.solve``), ``model.solve`` through the default backend (compiled: the warm
step behind the Python API) and in CasADi's virtual machine, cold C solves, the
vector batch (``solve_batch`` under a 0.02 N tip load), the tip error against Cosserat with 160 steps per segment, and the
C size and compile time. The table (``table``) names the machine and its load at the start.
After it comes the latency tail (``tail``): p50, p99, p99.9 and max of the C warm step (default
and bounded library, wall and CPU clock) and of warm ``model.solve`` over random actuator walks
of the Table 2 and Table 5 robots under load, the stage of the tail steps, and the cost of one
residual and one Jacobian evaluation; for the run's models among ``tail.TAIL_MODELS`` (``--quick``:
the run's models, Table 2 only, the default library).

Writes ``<build dir>/benchmark.md`` (``--output`` elsewhere); ``--write-docs`` also updates
``docs/benchmark.md``, which keeps the table of a full run on an idle machine. ``--quick`` is a
smoke run (one model, a short path, a small batch). Timings are not asserted anywhere.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

from ..codegen import CodegenSettings, backend, default_build_dir
from ..description import presets
from ..models.cosserat import CosseratModel
from .cases import MODEL_CASES, QUICK, QUICK_CASE, SMOKE_CASES, BenchSettings, actuation_path, workspace_slice
from .harness import compile_harness
from .measurements import bench_model
from .table import machine, markdown_table
from .walks import WalkSettings

DOCS_TABLE = Path(__file__).resolve().parents[2] / "docs" / "benchmark.md"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m ctr_casadi.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help=f"smoke run: {QUICK_CASE!r} only, short path, small batch")
    parser.add_argument("--models", nargs="+", default=None, metavar="LABEL",
                        help=f"model columns to run (default: all; --quick: {QUICK_CASE!r}); one of "
                             + ", ".join(repr(k) for k in {**MODEL_CASES, **SMOKE_CASES}))
    parser.add_argument("--steps", type=int, default=None, help="warm path steps (default 200, quick 10)")
    parser.add_argument("--repeats", type=int, default=None, help="C harness repetitions of the path (default 5, quick 1)")
    parser.add_argument("--batch", type=int, default=None, help="vector batch configurations (default 4000, quick 300)")
    parser.add_argument("--batch-density", type=int, default=None,
                        help="the batch is as dense as a sweep of this many configurations (default 1e6, quick 1e5)")
    parser.add_argument("--tail-steps", type=int, default=None,
                        help="steps of each random walk of the latency tail (default 100000, quick 300; 0: no tail)")
    parser.add_argument("--build-dir", type=Path, default=None, help="generated libraries and the table (default: "
                        "$CTR_CASADI_BUILD_DIR or ~/.cache/ctr_casadi)")
    parser.add_argument("--output", type=Path, default=None, help="Markdown file (default <build dir>/benchmark.md)")
    parser.add_argument("--write-docs", action="store_true", help=f"also write {DOCS_TABLE}")
    return parser


def _settings(args) -> BenchSettings:
    settings = QUICK if args.quick else BenchSettings()
    given = (("path_steps", args.steps), ("repeats", args.repeats), ("batch_size", args.batch),
             ("batch_density", args.batch_density))
    changes = {k: v for k, v in given if v is not None}
    return replace(settings, **changes)


def _cases(args) -> dict:
    known = {**MODEL_CASES, **SMOKE_CASES}
    labels = args.models or ([QUICK_CASE] if args.quick else list(MODEL_CASES))
    unknown = [label for label in labels if label not in known]
    if unknown:
        raise SystemExit(f"unknown model label(s) {unknown}; known: {sorted(known)}")
    return {label: known[label] for label in labels}


def _tail_walk(args):
    """The latency tail's walk settings (``walks.WalkSettings``), or None with ``--tail-steps 0``."""
    steps = args.tail_steps if args.tail_steps is not None else (300 if args.quick else WalkSettings().steps)
    if steps == 0:
        return None
    try:
        return WalkSettings(steps=steps)
    except ValueError as error:  # one line on stderr, exit 2
        print(f"python -m ctr_casadi.bench: --tail-steps: {error}", file=sys.stderr)
        raise SystemExit(2) from None


def _tail(args, walk, settings: BenchSettings, cases: dict, harness: Path, build_dir: Path) -> str:
    """The latency-tail section (``tail``), or "" without a walk (``--tail-steps 0``)."""
    from . import tail  # here, not at the top: ``python -m ctr_casadi.bench.tail`` runs that module as main
    if walk is None:
        return ""
    chosen = cases if args.quick else {label: make for label, make in cases.items() if label in tail.TAIL_MODELS}
    if not chosen:
        return "\n## Latency tail\n\n(not measured: none of the run's models is in ctr_casadi.bench.tail.TAIL_MODELS)\n"
    options = {"robots": ["Table 2"], "variants": ("default",)} if args.quick else {}
    rows, cost_rows = tail.run_tail(harness, build_dir, walk, chosen, cost_path=(settings.path_steps, settings.repeats),
                                    **options)
    return "\n## Latency tail\n\n" + tail.tail_table(rows, cost_rows, walk, settings.path_steps)


def main(argv=None) -> str:
    """Run the benchmark; returns the Markdown table (also printed and written)."""
    args = _parser().parse_args(argv)
    try:
        settings = _settings(args)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    cases = _cases(args)
    walk = _tail_walk(args)
    host = machine()  # the load average before this run adds its own
    build_dir = args.build_dir or default_build_dir()
    harness = compile_harness(build_dir, CodegenSettings().resolved_compiler())
    robot, loads = presets.table2(), presets.table3_loads()
    path = actuation_path(settings.path_steps)
    with backend.using("vm"):  # one solve: not worth compiling a Cosserat-160 library
        reference_tip = CosseratModel(robot, steps_per_segment=160).solve(path[0], loads).tip_position
    batch = workspace_slice(settings.batch_size, robot, settings.batch_density)
    rows = []
    for label, make in cases.items():
        print(f"benchmarking {label} ...", flush=True)
        rows.append(bench_model(label, make(robot), settings, harness, build_dir, path, loads, reference_tip, batch))
    table = markdown_table(rows, settings, host, "Table 3 tip forces") + _tail(args, walk, settings, cases, harness, build_dir)
    print(table)
    outputs = [args.output or build_dir / "benchmark.md"] + ([DOCS_TABLE] if args.write_docs else [])
    for output in outputs:
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(table)
        print(f"written to {output}")
    return table
