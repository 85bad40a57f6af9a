"""Starting points of the design NLP: random Table 2 actuations solved once (the generated C solve
of ``ctr_casadi.codegen``, or ``model.solve`` in the VM), and for each target the converged,
stable sample whose tip is closest.
"""

from __future__ import annotations

import numpy as np

from ctr_casadi import codegen
from ctr_casadi.apps.batch import solve_batch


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
    """``initial_samples`` random actuation variables (seeded) with |alpha_i - alpha_j| <= the bound."""
    s = problem.settings
    rng = np.random.default_rng(s.seed)
    lower, upper = problem.actuation_bounds()
    samples = []
    while len(samples) < s.initial_samples:
        v = rng.uniform(lower, upper)
        if np.ptp(v[:3]) <= s.max_relative_rotation:
            samples.append(v)
    return np.array(samples)


def solve_samples(problem, samples, progress=None):
    """(converged, unknowns, tips) of the samples with the Table 2 design under the load: solved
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


def stable_samples(problem, progress=None):
    """(actuation variables, unknowns, tips) of the converged samples whose stability margin is
    above the floor."""
    samples = sample_actuations(problem)
    converged, unknowns, tips = solve_samples(problem, samples, progress)
    keep = np.flatnonzero(converged & np.all(np.isfinite(unknowns), axis=1))
    margins, _ = problem.stability_margins(problem.table2_design, samples[keep], unknowns[keep])
    keep = keep[margins > problem.settings.stability_floor]
    if keep.size == 0:
        raise RuntimeError("no converged, stable starting sample: raise initial_samples")
    return samples[keep], unknowns[keep], tips[keep]


def initial_guess(problem, progress=None):
    """For each target: the converged, stable Table 2 sample whose tip is closest;
    (actuation variables K x 6, unknowns K x (n + 3))."""
    samples, unknowns, tips = stable_samples(problem, progress)
    chosen = [int(np.argmin(np.linalg.norm(tips - t, axis=1))) for t in problem.settings.targets()]
    return samples[chosen].copy(), unknowns[chosen].copy()
