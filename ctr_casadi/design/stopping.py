"""The stopping rule and the iteration progress: ``StopRule``, IPOPT's iteration callback, which
keeps a per-iteration history, moves a tqdm bar and stops the solve when the rule is met.

The rule (free design) stops IPOPT (status ``User_Requested_Stop``) at the first iteration where
(1) every target's NLP tip is within ``nlp_reach_tolerance`` of its target, (2) max |residual| <=
``residual_tolerance`` and the relative-rotation rows (and corridor / stability rows) hold, (3)
the design has settled: max_i |d_i - d_i(previous)| / max(|d_i|, 1) <= ``settle_tolerance`` in
each of the last ``settle_iterations`` iterations, and (4) an independent cold ``model.solve`` at
every target's actuation with the current design lands within ``reach_tolerance`` of the target
(at every node inside the corridor, if any). With the design fixed, (3)-(4) are replaced by "no
tip moved more than ``settle_tip_motion`` in each of the last ``settle_iterations`` iterations":
the best reachable tips. IPOPT's own status is reported as it is beside the rule's verdict.
"""

from __future__ import annotations

import sys
import time

import casadi as ca
import numpy as np
from tqdm import tqdm

STOPPING_RULE = (
    "IPOPT's iteration callback stops the solve (User_Requested_Stop) at the first iteration where "
    "(1) every target's NLP tip is within nlp_reach_tolerance of its target, (2) max |residual| <= "
    "residual_tolerance and |alpha_i - alpha_j| <= the bound (and the corridor rows hold), (3) the "
    "design changed by at most settle_tolerance (relative, max over the design parameters) in each of the "
    "last settle_iterations iterations, and (4) an independent cold model.solve at every target's "
    "actuation with the current design lands within reach_tolerance of its target (and inside the "
    "corridor at every node). Fixed design: (3)-(4) become 'no tip moved more than settle_tip_motion "
    "in each of the last settle_iterations iterations'.")


def iteration_bar(settings, label: str):
    """A tqdm bar of IPOPT's iterates (0 .. max_iter: ``max_iter + 1`` in all), or None."""
    if not settings.progress:
        return None
    return tqdm(total=settings.max_iter + 1, desc=label, unit="iterate", leave=False, file=sys.stderr)


class StopRule(ca.Callback):
    """IPOPT's iteration callback (module docstring). Returns 1 (stop) when the rule is met."""

    def __init__(self, nlp, free_design: bool, parameters):
        ca.Callback.__init__(self)
        self.nlp, self.free_design, self.parameters = nlp, free_design, parameters
        self.settings = nlp.problem.settings
        self.iteration = -1
        self.history: list[dict] = []
        self.settled = 0
        self.previous_design = self.previous_tips = None
        self.met = ""
        """"reached" (free design), "settled" (fixed design) or "" (the rule did not stop it)."""
        self.first_reached_iteration = None
        self.verifications = 0
        self.next_verification = 0
        self.time_s = 0.0
        self.bar = None
        self.construct("design_stop_rule", {})

    # casadi.Callback interface (the nlpsol outputs x, f, g, lam_x, lam_g, lam_p)
    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        sizes = {"x": self.nlp.n_x, "lam_x": self.nlp.n_x, "g": self.nlp.n_g, "lam_g": self.nlp.n_g,
                 "lam_p": self.nlp.n_p, "f": 1}
        return ca.Sparsity.dense(sizes[name], 1)

    def eval(self, arg):
        started = time.perf_counter()
        try:
            x, g = (np.asarray(arg[k], dtype=float).ravel() for k in (0, 2))
            return [self._check(x, float(arg[1]), g)]
        finally:
            self.time_s += time.perf_counter() - started

    # --- the rule ------------------------------------------------------------------------
    def _measure(self, x, f, g) -> dict:
        """This iterate's tip errors, residual, row checks, design change and tip motion."""
        s, nlp = self.settings, self.nlp
        design, actuations, _ = nlp.unpack(x)
        tips = nlp.tips(x, self.parameters)
        errors = np.linalg.norm(tips - nlp.targets, axis=1)
        residual = float(np.max(np.abs(g[nlp.residual_rows]))) if nlp.residual_rows.size else 0.0
        rows_ok = bool(np.all(np.abs(g[nlp.rotation_rows]) <= s.max_relative_rotation + 1e-9)) and nlp.extra_rows_ok(g)
        change = 0.0
        if self.previous_design is not None and self.free_design:
            change = float(np.max(np.abs(design - self.previous_design) / np.maximum(np.abs(design), 1.0)))
        motion = np.inf if self.previous_tips is None else float(np.max(np.linalg.norm(tips - self.previous_tips, axis=1)))
        self.previous_design, self.previous_tips = design.copy(), tips.copy()
        return {"design": design, "actuations": actuations, "errors": errors, "residual": residual,
                "feasible": residual <= s.residual_tolerance and rows_ok, "change": change, "motion": motion}

    def _check(self, x, f, g) -> float:
        s = self.settings
        self.iteration += 1
        m = self._measure(x, f, g)
        reached = bool(np.all(m["errors"] <= s.nlp_reach_tolerance)) and m["feasible"]
        if reached and self.first_reached_iteration is None:
            self.first_reached_iteration = self.iteration
        if self.free_design:
            settled = reached and self.iteration > 0 and m["change"] <= s.settle_tolerance
        else:
            settled = m["feasible"] and m["motion"] <= s.settle_tip_motion
        self.settled = self.settled + 1 if settled else 0
        self.history.append({"iteration": self.iteration, "objective": f, "max_tip_error_mm": 1e3 * float(m["errors"].max()),
                             "reached": int(np.sum(m["errors"] <= s.nlp_reach_tolerance)),
                             "residual_max": m["residual"], "design_change": m["change"],
                             "tip_motion_mm": 1e3 * m["motion"]})
        self._advance(m)
        if not s.stop_rule or self.settled < s.settle_iterations:
            return 0.0
        if not self.free_design:
            self.met = "settled"
            return 1.0
        return self._verify(m)

    def _verify(self, m) -> float:
        """Rule (4): the cold solves; if one misses, the next try waits ``settle_iterations``."""
        s = self.settings
        if self.iteration < self.next_verification:
            return 0.0
        self.verifications += 1
        rows = self.nlp.problem.verify_point(m["design"], m["actuations"], self.nlp.targets)
        if all(r["converged"] and r["error_m"] <= s.reach_tolerance and r["inside_corridor"] for r in rows):
            self.met = "reached"
            return 1.0
        self.next_verification = self.iteration + s.settle_iterations
        return 0.0

    # --- progress ------------------------------------------------------------------------
    def _advance(self, m) -> None:
        if self.bar is None:
            return
        if self.bar.n >= self.bar.total:  # never more iterates than the bar's total
            self.bar.total = self.bar.n + 1
        self.bar.update(1)
        close = int(np.sum(m["errors"] <= self.settings.nlp_reach_tolerance))
        self.bar.set_postfix_str(f"{close}/{len(m['errors'])} within {1e3 * self.settings.nlp_reach_tolerance:g} mm, "
                                 f"max error {1e3 * m['errors'].max():.3g} mm, residual {m['residual']:.1e}")

    def close(self, status: str) -> None:
        """Close the bar with IPOPT's status and the rule's verdict."""
        if self.bar is not None:
            self.bar.set_postfix_str(f"{status}, rule {self.met or 'not met'}")
            self.bar.close()
            self.bar = None
