"""The pure C timing harness (``examples/c/bench_harness.c``): dlopen a generated library, call one
function over records of its inputs, time every call (wall clock or
the thread's CPU time)."""

from __future__ import annotations

import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from ..codegen import GeneratedModel

HARNESS_SOURCE = Path(__file__).resolve().parents[2] / "examples" / "c" / "bench_harness.c"


def compile_harness(build_dir: Path, compiler: str) -> Path:
    """The harness executable in ``build_dir`` (compiled every run: it is small)."""
    build_dir.mkdir(parents=True, exist_ok=True)
    executable = build_dir / "bench_harness"
    subprocess.run([compiler, "-O2", str(HARNESS_SOURCE), "-o", str(executable), "-ldl", "-lm"], check=True)
    return executable


def records(generated: GeneratedModel, role: str, rows: list[dict]) -> list[np.ndarray]:
    """One input record per row: the role's inputs (by name, in its order) concatenated; a
    missing ``p`` of a specialized library is skipped."""
    names = generated.compiled(role).name_in
    return [np.concatenate([np.ravel(row[name], order="F") for name in names]) for row in rows]


def run_raw(harness: Path, library: Path, symbol: str, inputs: list[np.ndarray], mode: str, repeats: int,
            n_out: int, clock: str = "wall", with_times: bool = False) -> tuple[dict, np.ndarray]:
    """Time the C function ``symbol`` of ``library`` over the records ``inputs`` in ``mode`` (cold,
    warm, fixed, carry, carry2, carry3, carry4, carrygood: see the harness source) with the ``clock`` (``wall``: CLOCK_MONOTONIC,
    ``cpu``: the thread's CPU time); returns (stats: median_us, mean_us, min_us, p99_us, p999_us,
    max_us, calls, converged, records, and with ``with_times`` "times_us", every call's time in
    call order; the outputs of the last repetition, one row of ``n_out`` values per record)."""
    if clock not in ("wall", "cpu"):
        raise ValueError(f"clock must be 'wall' or 'cpu', got {clock!r}")
    with tempfile.TemporaryDirectory() as tmp:
        source, target, timing = Path(tmp) / "in.bin", Path(tmp) / "out.bin", Path(tmp) / "times.bin"
        np.concatenate([[len(inputs)], np.concatenate(inputs)]).astype(np.float64).tofile(source)
        command = [str(harness), str(library), symbol, mode, str(source), str(target), str(repeats), clock]
        done = subprocess.run(command + ([str(timing)] if with_times else []), capture_output=True, text=True,
                              check=True)
        flat = np.fromfile(target, dtype=np.float64).reshape(len(inputs), n_out)
        stats = json.loads(done.stdout)
        if with_times:
            stats["times_us"] = np.fromfile(timing, dtype=np.float64)
    return stats, flat


def run_harness(harness: Path, generated: GeneratedModel, role: str, inputs: list[np.ndarray], mode: str,
                repeats: int, clock: str = "wall", with_times: bool = False) -> tuple[dict, dict]:
    """``run_raw`` of the library's ``role``; the outputs by name."""
    function = generated.compiled(role)
    sizes = [s.nnz for s in function.sparsity_out]
    stats, flat = run_raw(harness, generated.library, generated.function_names[role], inputs, mode, repeats,
                          sum(sizes), clock, with_times)
    offsets = np.cumsum([0] + sizes)
    outputs = {name: flat[:, offsets[k]:offsets[k + 1]] for k, name in enumerate(function.name_out)}
    return stats, outputs
