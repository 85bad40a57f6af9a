"""Starting points of the design NLP: random actuations of the start robot solved once (the
generated C solve of ``ctr_casadi.codegen``, or ``model.solve`` in the VM), and for each target
the converged, stable sample whose tip is closest (margins computed only for the samples looked at).

How many samples matters more than anything else measured at scale: the starts decide which
design the NLP settles into (``DesignSettings.initial_samples``, README scale table).
"""

from __future__ import annotations

import numpy as np

from .. import codegen
from ..apps.batch import solve_batch
from . import actuation


def sample_solver(problem):
    """The generated C solve of the problem's model (cached by its own hash) for the samples, or
    None when the kernels run in the VM (no compiler). No lock: ``codegen.generate`` stages each
    build in a folder of its own and publishes it by one atomic rename, so parallel sweep workers
    end with one build."""
    build = problem.settings.build
    if problem._sample_solver is None and build.backend != "vm" and build.resolved_compiler() is not None:
        problem._sample_solver = codegen.generate(
            problem.model, with_jacobians=False, with_warm_step=False, compiler=build.resolved_compiler(),
            cflags=build.resolved_cflags(), out_dir=build.directory())
    return problem._sample_solver


def sample_actuations(problem) -> np.ndarray:
    """``initial_samples`` random actuation variables (seeded), alpha_i in [-pi, pi] with
    |alpha_i - alpha_j| <= the bound, betas within the start robot's lengths."""
    s, n = problem.settings, problem.n_tubes
    rng = np.random.default_rng(s.seed)
    lower, upper = actuation.sampling_bounds([t.length for t in problem.robot.tubes], s)
    samples = []
    while len(samples) < s.initial_samples:
        v = rng.uniform(lower, upper)
        if np.ptp(v[:n]) <= s.max_relative_rotation:
            samples.append(v)
    return np.array(samples)


def solve_samples(problem, samples, progress=None):
    """(converged, unknowns, tips) of the samples with the start design under the load: solved
    unloaded, then loaded from the unloaded unknowns (one batch of generated C each; the same
    roots as the cold ``model.solve``, checked on 200 samples: max tip difference 4e-12 m), or by
    ``model.solve`` in the VM."""
    actuations = [problem.actuation_of(v) for v in samples]
    solver = sample_solver(problem)
    threads = problem.settings.threads
    if solver is not None:
        unloaded = solve_batch(solver, actuations, None, threads=threads)
        loaded = solve_batch(solver, actuations, problem.loads, guesses=unloaded.unknowns, threads=threads)
        if progress is not None:
            progress(len(samples))
        return unloaded.converged & loaded.converged, loaded.unknowns, loaded.tip_position
    converged, unknowns, tips = [], [], []
    for actuation in actuations:
        solution = problem.model.solve(actuation, problem.loads)
        converged.append(solution.converged)
        unknowns.append(solution.unknowns)
        tips.append(solution.tip_position)
        if progress is not None:
            progress(1)
    return np.array(converged), np.array(unknowns), np.array(tips)


def closest_stable(problem, samples, unknowns, tips, targets, chunk: int = 8) -> np.ndarray:
    """Index of the closest sample with a stability margin above the floor, per target. The
    margins (a Jacobian and an SVD each) are computed only for the samples that are looked at:
    the ``chunk`` closest of every target still without a start, then the next ``chunk``."""
    floor = problem.settings.stability_floor
    ok = np.flatnonzero(np.all(np.isfinite(unknowns), axis=1))
    orders = [ok[np.argsort(np.linalg.norm(tips[ok] - target, axis=1))] for target in targets]
    margins = np.full(len(samples), np.nan)
    chosen = np.full(len(targets), -1)
    for depth in range(0, ok.size, chunk):
        pending = np.flatnonzero(chosen < 0)
        if pending.size == 0:
            break
        looked = [orders[i][depth : depth + chunk] for i in pending]
        need = np.unique(np.concatenate(looked))
        need = need[np.isnan(margins[need])]
        if need.size:
            margins[need] = problem.stability_margins(problem.space.start, samples[need], unknowns[need])[0]
        for i, candidates in zip(pending, looked):
            stable = candidates[margins[candidates] > floor]
            if stable.size:
                chosen[i] = stable[0]
    if np.any(chosen < 0):
        raise RuntimeError("no converged, stable starting sample for some target: raise initial_samples")
    return chosen


def initial_guess(problem, progress=None):
    """For each target: the converged, stable sample of the start design whose tip is closest;
    (actuation variables K x 2n, unknowns K x n_z)."""
    samples = sample_actuations(problem)
    converged, unknowns, tips = solve_samples(problem, samples, progress)
    keep = np.flatnonzero(converged)
    chosen = keep[closest_stable(problem, samples[keep], unknowns[keep], tips[keep], problem.targets)]
    return samples[chosen].copy(), unknowns[chosen].copy()
