"""One configuration of the cold-start study: the Python and the generated cold solve, each
classified by status, and the reference they must both match, the slow fine-step load path.

The statuses are those of ``ctr_casadi.numerics.status.SolveStatus`` (``sol.status`` when the
solution carries one); the study adds its own checks on top of every solve that reports
"CONVERGED":

- ``UNSTABLE_BY_CERTIFICATE``: the stability certificate (``model.certificate``, the model's
  conjugate-point test of ``ctr_casadi.models.certificate``, evaluated in the VM at the solve's
  unknowns) refutes the root. The Python solve applies it itself (a refuted root comes back
  ``UNSTABLE``); the generated functions called directly (``GeneratedModel.solve``) judge by the
  det sign alone, so their CONVERGED roots are certified here, with the same function;
- ``UNSTABLE_BY_DET``: sign det(d residual / d z) at the solution differs from the unloaded
  robot's at the same actuation (the study's own branch test, independent of the solver's);
- ``OFF_PATH``: the tip is more than ``BRANCH_TOLERANCE`` from the end of the fine load path, i.e.
  the solve reported another equilibrium than the one the robot reaches when the load is applied
  slowly. A converged solve that lands elsewhere is a failure, not a success.

The fine load path starts at the Python solve of the unloaded robot and applies the load in
``steps`` equal increments, each a ``<name>_warm_step`` (chord steps from the previous root with
the carried Jacobian). It is undecided (the case is counted, not judged) if a step fails, if a step
needed the full re-solve (stage 2, which may jump), or if the det sign at its end differs from the
unloaded one (a fold on the load path: the robot snaps under this load).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

import ctr_casadi as cc
from ctr_casadi.codegen.backend import using
from ctr_casadi.numerics.stability import det_sign

#: Tips farther apart than this [m] are different equilibria (converged solves agree to ~1e-12 m).
BRANCH_TOLERANCE = 1e-6
#: Load increments of the fine load path.
FINE_STEPS = 400


@dataclass
class FinePath:
    """The end of the fine load path, or why there is none."""

    outcome: str
    """"ok", "unloaded-failed", "step-failed", "re-solved" or "fold"."""
    tip: np.ndarray | None = None
    sign: int = 0
    """sign det(d residual / d z) of the unloaded robot (0 if it did not converge)."""

    @property
    def decided(self) -> bool:
        return self.outcome == "ok"


def fine_load_path(model, generated, actuation: cc.Actuation, loads: cc.Loads, steps: int = FINE_STEPS) -> FinePath:
    """The load applied in ``steps`` increments from the unloaded robot (module docstring)."""
    q, w, p = model.encode(actuation, loads)
    with using("vm"):
        unloaded = model.solve(actuation, cc.Loads())
    if not unloaded.converged:
        return FinePath("unloaded-failed")
    jacobian = model.shooting_jacobian_function
    sign = det_sign(jacobian(unloaded.unknowns, q, np.zeros_like(w), p))
    stepper = generated.stepper(cc.Loads(), guess=unloaded.unknowns)
    for k in range(1, steps + 1):
        step = stepper.step(q, w * (k / steps))
        if not step.converged:
            return FinePath("step-failed", sign=sign)
        if step.stage == 2:
            return FinePath("re-solved", sign=sign)
    if det_sign(jacobian(step.z, q, w, p)) != sign:
        return FinePath("fold", sign=sign)
    return FinePath("ok", step.tip_position.copy(), sign)


def status_name(solution: cc.Solution) -> str:
    """The solve's own status: ``solution.status`` if it has one, else from ``converged`` and
    the residual (``ITERATION_LIMIT`` or ``NON_FINITE``)."""
    status = getattr(solution, "status", None)
    if status is not None:
        return status.name
    if solution.converged:
        return "CONVERGED"
    finite = np.all(np.isfinite(solution.tip_position)) and np.isfinite(solution.residual_norm)
    return "ITERATION_LIMIT" if finite else "NON_FINITE"


#: The certificate's verdicts on a root (``certificate_verdict``).
VERDICTS = ("certified", "inconclusive", "refuted", "none", "")


def certificate_verdict(model, solution: cc.Solution) -> tuple[str, float, str]:
    """(verdict, certificate margin, failure) of the solve's root by ``model.certificate``:
    "certified" (conclusive and certified), "inconclusive" (the nodes are too coarse for the
    eigenvalue count: judged by the det sign alone), "refuted" (conclusive, not certified),
    "none" (no certificate for this model or load), or "" when the solve ended on no root (any
    status but CONVERGED and UNSTABLE, or non-finite unknowns)."""
    unknowns = getattr(solution, "unknowns", None)
    if status_name(solution) not in ("CONVERGED", "UNSTABLE") or unknowns is None \
            or not np.all(np.isfinite(unknowns)):
        return "", float("nan"), ""
    verdict = model.certificate(solution)
    if verdict is None:
        return "none", float("nan"), ""
    name = "certified" if verdict.certified else "refuted" if verdict.refuted else "inconclusive"
    return name, verdict.margin, verdict.failure


def judged_status(solution: cc.Solution, verdict: str) -> str:
    """The status with the certificate applied: a CONVERGED root it refutes is ``UNSTABLE`` (what
    the Python solve reports for it), so that Python and C statuses compare like with like."""
    status = status_name(solution)
    return "UNSTABLE" if status == "CONVERGED" and verdict == "refuted" else status


def outcome(solution: cc.Solution, model, fine: FinePath, verdict: str | None = None) -> str:
    """"ok", or the reason this solve fails: its status, ``UNSTABLE_BY_CERTIFICATE``,
    ``UNSTABLE_BY_DET`` or ``OFF_PATH``. ``verdict``: ``certificate_verdict``'s, computed if None."""
    status = status_name(solution)
    if status != "CONVERGED":
        return status
    if (certificate_verdict(model, solution)[0] if verdict is None else verdict) == "refuted":
        return "UNSTABLE_BY_CERTIFICATE"
    q, w, p = model.encode(solution.actuation, solution.loads)
    if fine.sign and det_sign(model.shooting_jacobian_function(solution.unknowns, q, w, p)) != fine.sign:
        return "UNSTABLE_BY_DET"
    if fine.decided and np.linalg.norm(solution.tip_position - fine.tip) > BRANCH_TOLERANCE:
        return "OFF_PATH"
    return "ok"


def _distance(a, b) -> float:
    return float(np.linalg.norm(a - b)) if a is not None and b is not None else float("nan")


def check_configuration(model, generated, actuation: cc.Actuation, loads: cc.Loads,
                        fine_steps: int = FINE_STEPS) -> dict:
    """One row: the Python and generated cold solves of (actuation, loads), their statuses,
    certificate verdicts (``certificate_verdict``, both with the model's certificate), judged
    statuses and outcomes, the tips' distances to each other and to the fine load path, and the times."""
    start = time.perf_counter()
    with using("vm"):  # the Python column is the Python solve, whatever CTR_CASADI_BACKEND says
        python = model.solve(actuation, loads)
    python_time = time.perf_counter() - start
    start = time.perf_counter()
    generated_solve = generated.solve(actuation, loads)
    c_time = time.perf_counter() - start
    fine = fine_load_path(model, generated, actuation, loads, fine_steps)
    both = python.converged and generated_solve.converged
    certificates = {"python": certificate_verdict(model, python), "c": certificate_verdict(model, generated_solve)}
    verdicts = {side: certificates[side][0] for side in certificates}
    return {
        "load_number": model.load_number(actuation, loads),
        "python_status": status_name(python), "c_status": status_name(generated_solve),
        "python_outcome": outcome(python, model, fine, verdicts["python"]),
        "c_outcome": outcome(generated_solve, model, fine, verdicts["c"]),
        "python_certificate": verdicts["python"], "c_certificate": verdicts["c"],
        "python_judged_status": judged_status(python, verdicts["python"]),
        "c_judged_status": judged_status(generated_solve, verdicts["c"]),
        "python_certificate_margin": certificates["python"][1], "c_certificate_margin": certificates["c"][1],
        "python_certificate_failure": certificates["python"][2], "c_certificate_failure": certificates["c"][2],
        "fine_path": fine.outcome,
        "tip_python_c_m": _distance(python.tip_position, generated_solve.tip_position) if both else float("nan"),
        "python_to_fine_m": _distance(python.tip_position, fine.tip) if python.converged else float("nan"),
        "c_to_fine_m": _distance(generated_solve.tip_position, fine.tip) if generated_solve.converged else float("nan"),
        "python_reason": getattr(python, "reason", ""), "c_reason": getattr(generated_solve, "reason", ""),
        "python_time_s": python_time, "c_time_s": c_time,
        "alpha": " ".join(f"{v:.6f}" for v in actuation.alpha), "beta": " ".join(f"{v:.6f}" for v in actuation.beta),
    }
