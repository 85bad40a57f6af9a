"""Per-target kernels of the design NLP: everything IPOPT needs from one target, as CasADi
Functions of that target's variables alone, so that the NLP of any number of targets is a map
of the same few Functions (one C build for every target count, target set and start).

Per target k the variables are y_k = [a_k, z_k]: the actuation a = [alpha (3, rad), beta_3 (mm),
beta_1 - beta_2 (mm), beta_2 - beta_3 (mm)] and the PCS shooting unknowns z (n + 3); the design
d = [kappa_1..3 (1/m), Lc_1..3 (mm)] is shared by all targets. The kernel inputs are

    y (12), d (6), w (the model's load vector), c (variant parameters), and for the derivative
    kernels T (target, m), sigma (objective multiplier) and lam (constraint multipliers).

The constraint rows of one target, g_k (all from ONE call of ``model.graph``):

    residual (n + 3)                      = 0    the model's shooting residual (equilibrium)
    alpha_i - alpha_j (3 pairs)           in [-max rotation, max rotation]
    corridor rows (one per node but s=0)  <= 0   variant "corridor" (``corridor.smooth_constraint``
                                                 on the graph's ``states`` rows 1:4)
    u^T (d residual / d z) v              >= sigma_floor   variant "stability" (u, v: the
                                                 singular vectors of the smallest singular value
                                                 at the previous solve, as parameters)

and its objective term SCALE |tip_k - T_k|^2 (tip errors in mm^2).

Kernels (``KERNEL_ROLES``):
    E  (y, d, w, c)                -> g, tip
    G  (y, d, w, c, T)             -> obj, d obj / d y, d obj / d d   (one reverse sweep)
    J  (y, d, w, c)                -> g, tip, d [g; tip] / d y, d [g; tip] / d d
    H  (y, d, w, c, T, s, lam, mu) -> the Hessian of s obj + lam^T g + mu^T tip: blocks yy, yd, dd

(the tip rows of J and the mu input of H serve the "reach" NLP, in which tip_k = T_k are
constraints; the least-squares NLP uses obj and s).

The graph is called through a wrapper whose derivatives are built ``derivative_directions``
directions at a time (CasADi ``max_num_dir``; ``ShapeModel.graph_with_directions``), so the
generated C holds the derivative code of ONE piece of the PCS chain (the model's mapaccum),
not an unrolled expression per target: 0.56 MB of C at 5 pieces per section. The fully expanded
SX alternative (``Function.expand``) has 13 k instructions for E but 0.37 M for J and 1.2 M
for H (40 MB of C, which gcc could not compile here) -- measured, see the README.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


from . import corridor as corridor_geometry

#: The kernels every variant has.
KERNEL_ROLES = ("E", "G", "J", "H")
#: Objective scale: tip errors in mm (1 / (1 mm)^2).
OBJECTIVE_SCALE = 1e6
#: Alpha pairs of the relative-rotation rows.
ALPHA_PAIRS = ((0, 1), (0, 2), (1, 2))


@dataclass(frozen=True)
class Variant:
    """Which optional constraint rows a target's kernels carry."""

    corridor: bool = False
    """Corridor rows at every node of the state output but the base."""
    stability: bool = False
    """One row u^T J_z v (the linearised stability margin)."""

    @property
    def tag(self) -> str:
        return "base" + ("_corridor" if self.corridor else "") + ("_stability" if self.stability else "")


class TargetKernels:
    """The kernels of one variant for a design problem's model (built in MX, not compiled)."""

    def __init__(self, problem, variant: Variant, derivative_directions: int):
        model = problem.model
        self.variant = variant
        self.n_unknowns = nz = model.n_unknowns
        self.n_y = 6 + nz
        self.n_d = 2 * problem.n_tubes
        self.n_w = model.load_size
        n_nodes = model.graph.size2_out(3)
        self.n_corridor = n_nodes - 1 if variant.corridor else 0
        self.n_c = (len(corridor_geometry.PARAMETER_NAMES) if variant.corridor else 0) + (2 * nz if variant.stability else 0)
        graph = model.graph_with_directions(derivative_directions)
        y, d, w = ca.MX.sym("y", self.n_y), ca.MX.sym("d", self.n_d), ca.MX.sym("w", self.n_w)
        c = ca.MX.sym("c", self.n_c)
        a, z = y[:6], y[6:]
        q = ca.vertcat(a[0:3], problem.beta_from(a[3], a[4:6]))
        p = ca.DM(problem.p_fixed) + ca.DM(problem.selection) @ d
        out = graph.call({"z": z, "q": q, "w": w, "p": p})  # the one graph evaluation
        residual, tip = out["residual"], out["tip_position"]
        rows = [residual, ca.vertcat(*[a[i] - a[j] for i, j in ALPHA_PAIRS])]
        offset = 0
        if variant.corridor:
            count = len(corridor_geometry.PARAMETER_NAMES)
            backbone = out["states"][model.state_layout.position, 1:]  # every node but the base
            rows.append(corridor_geometry.smooth_constraint(backbone, c[offset : offset + count]).T)
            offset += count
        if variant.stability:
            u, v = c[offset : offset + nz], c[offset + nz : offset + 2 * nz]
            direction = ca.vertcat(ca.MX.zeros(6, 1), v)  # d/dz only (z = y[6:])
            rows.append(ca.dot(u, ca.jtimes(residual, y, direction)))
        g = ca.vertcat(*rows)
        self.n_g = g.numel()
        self.rows = {"residual": (0, nz), "rotation": (nz, nz + 3)}
        start = nz + 3
        if variant.corridor:
            self.rows["corridor"] = (start, start + self.n_corridor)
            start += self.n_corridor
        if variant.stability:
            self.rows["stability"] = (start, start + 1)
        T, sigma, lam, mu = ca.MX.sym("T", 3), ca.MX.sym("sigma"), ca.MX.sym("lam", self.n_g), ca.MX.sym("mu", 3)
        objective = OBJECTIVE_SCALE * ca.sumsqr(tip - T)
        x = ca.vertcat(y, d)
        ny = self.n_y
        grad = ca.gradient(objective, x)
        jac = ca.jacobian(ca.vertcat(g, tip), x)
        hess = ca.densify(ca.hessian(sigma * objective + ca.dot(lam, g) + ca.dot(mu, tip), x)[0])
        base = [y, d, w, c]
        names = ["y", "d", "w", "c"]
        self.functions = {
            "E": ca.Function("E", base, [g, tip], names, ["g", "tip"]),
            "G": ca.Function("G", base + [T], [objective, grad[:ny], grad[ny:]], names + ["T"], ["obj", "grad_y", "grad_d"]),
            "J": ca.Function("J", base, [g, tip, ca.densify(jac[:, :ny]), ca.densify(jac[:, ny:])], names,
                             ["g", "tip", "jac_y", "jac_d"]),
            "H": ca.Function("H", base + [T, sigma, lam, mu], [hess[:ny, :ny], hess[:ny, ny:], hess[ny:, ny:]],
                             names + ["T", "sigma", "lam", "mu"], ["h_yy", "h_yd", "h_dd"]),
        }

    def instructions(self) -> dict:
        """CasADi instruction counts of the kernels (MX level: calls of the model's SX pieces)."""
        return {role: int(f.n_instructions()) for role, f in self.functions.items()}


def expanded_instruction_counts(kernels: TargetKernels) -> dict:
    """Instruction counts of E, J and H expanded to SX with CSE (the alternative the study
    measured and did not take: slow to build, too large to compile)."""
    out = {}
    for role in ("E", "J", "H"):
        f = kernels.functions[role].expand()
        args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
        out[role] = int(ca.Function(role + "_cse", args, f.call(args), {"cse": True}).n_instructions())
    return out


def kernel_points(kernels: TargetKernels, y, d, w, c=None) -> list:
    """Numeric (g, tip) of one target (for checks)."""
    c = np.zeros(kernels.n_c) if c is None else c
    return [np.asarray(v).ravel() for v in kernels.functions["E"](y, d, w, c)]
