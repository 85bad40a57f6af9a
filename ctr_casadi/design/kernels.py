"""Per-target kernels of the design NLP: everything IPOPT needs from one target, as CasADi
Functions of that target's variables alone, so that the NLP of any number of targets is a map
of the same few Functions (one C build for every target count, target set and start).

Per target k the variables are y_k = [a_k, z_k]: the actuation variables a (``actuation.py``,
2 n) and the PCS shooting unknowns z; the design d (``parameters.py``) is shared by all
targets. The kernel inputs are y, d, w (the model's load vector), c (variant parameters), and for
the derivative kernels T (target, m), sigma (objective multiplier) and lam (constraint multipliers).

The constraint rows of one target, g_k (all from ONE call of ``model.graph``):

    residual (n_z)                        = 0    the model's shooting residual (equilibrium)
    alpha_i - alpha_j (every pair i < j)  in [-max rotation, max rotation]
    ordering (n, only with a free length) >= 0   tip order and exposed outer tube [mm]
    corridor rows (one per node but s=0)  <= 0   variant "corridor" (``polyline.smooth_rows``)
    u^T (d residual / d z) v              >= sigma_floor   variant "stability"

and its objective term SCALE |tip_k - T_k|^2 (tip errors in mm^2).

Kernels (``KERNEL_ROLES``):
    E  (y, d, w, c)                -> g, tip
    G  (y, d, w, c, T)             -> obj, d obj / d y, d obj / d d   (one reverse sweep)
    J  (y, d, w, c)                -> g, tip, d [g; tip] / d y, d [g; tip] / d d
    H  (y, d, w, c, T, s, lam, mu) -> the Hessian of s obj + lam^T g + mu^T tip: blocks yy, yd, dd

The graph is called through a wrapper whose derivatives are built ``derivative_directions``
directions at a time (``ShapeModel.graph_with_directions``), so the generated C holds the
derivative code of ONE piece of the PCS chain, not an unrolled expression per target (the fully
expanded SX kernels of the Table 2 robot: 1.2 M instructions for H, 40 MB of C that gcc could
not compile; studies/design_optimization/README.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import actuation
from . import polyline

#: The kernels every variant has.
KERNEL_ROLES = ("E", "G", "J", "H")
#: Objective scale: tip errors in mm (1 / (1 mm)^2).
OBJECTIVE_SCALE = 1e6


@dataclass(frozen=True)
class Variant:
    """Which optional constraint rows a target's kernels carry."""

    corridor_vertices: int = 0
    """Points P of the corridor's centreline (0: no corridor): corridor rows at every node of the
    state output but the base (the polyline's coordinates are kernel parameters, P is not)."""
    corridor_open: bool = False
    """The corridor's exit half-space is allowed (``Corridor.open_exit``)."""
    stability: bool = False
    """One row u^T J_z v (the linearised stability margin)."""

    @property
    def corridor(self) -> bool:
        return self.corridor_vertices > 0

    @property
    def tag(self) -> str:
        corridor = f"_corridor{self.corridor_vertices}{'o' if self.corridor_open else 'c'}" if self.corridor else ""
        return "base" + corridor + ("_stability" if self.stability else "")


class TargetKernels:
    """The kernels of one variant for a design problem's model (built in MX, not compiled)."""

    def __init__(self, problem, variant: Variant, derivative_directions: int):
        model, space, n = problem.model, problem.space, problem.n_tubes
        self.variant = variant
        self.n_a = actuation.size(n)
        self.n_unknowns = nz = model.n_unknowns
        self.n_y, self.n_d, self.n_w = self.n_a + nz, space.size, model.load_size
        self.n_corridor = model.graph.size2_out(3) - 1 if variant.corridor else 0
        self.n_c = (polyline.parameter_count(variant.corridor_vertices) if variant.corridor else 0) + \
            (2 * nz if variant.stability else 0)
        graph = model.graph_with_directions(derivative_directions)
        y, d, w = ca.MX.sym("y", self.n_y), ca.MX.sym("d", self.n_d), ca.MX.sym("w", self.n_w)
        c = ca.MX.sym("c", self.n_c)
        a, z = y[: self.n_a], y[self.n_a :]
        p = ca.DM(space.p_fixed) + ca.DM(space.selection) @ d
        out = graph.call({"z": z, "q": actuation.q_of(a, n), "w": w, "p": p})  # the one graph evaluation
        residual, tip = out["residual"], out["tip_position"]
        pairs = actuation.rotation_pairs(n)
        rows = {"residual": residual, "rotation": ca.vertcat(*[a[i] - a[j] for i, j in pairs]) if pairs else ca.MX(0, 1)}
        if space.lengths_free:
            parts = space.layout.split(p)
            lengths = [parts.straight_length[i] + parts.curved_length[i] for i in range(n)]
            rows["ordering"] = actuation.ordering_rows(a, lengths, n, problem.settings.min_exposed_length)
        offset, corridor = 0, None
        if variant.corridor:
            count = polyline.parameter_count(variant.corridor_vertices)
            backbone = out["states"][model.state_layout.position, 1:]  # every node but the base
            node = polyline.node_functions(variant.corridor_vertices, variant.corridor_open, backbone.size2())
            corridor = (backbone, c[offset : offset + count], node)
            rows["corridor"] = node[0](backbone, corridor[1]).T
            offset += count
        if variant.stability:
            u, v = c[offset : offset + nz], c[offset + nz : offset + 2 * nz]
            direction = ca.vertcat(ca.MX.zeros(self.n_a, 1), v)  # d/dz only
            rows["stability"] = ca.dot(u, ca.jtimes(residual, y, direction))
        self.rows, start = {}, 0
        for kind, block in rows.items():
            self.rows[kind] = (start, start + block.numel())
            start += block.numel()
        self.n_g = start
        self.functions = _functions(y, d, w, c, rows, tip, self.n_y, corridor)

    def instructions(self) -> dict:
        """CasADi instruction counts of the kernels (MX level: calls of the model's SX pieces)."""
        return {role: int(f.n_instructions()) for role, f in self.functions.items()}


def _functions(y, d, w, c, rows: dict, tip, ny: int, corridor=None) -> dict:
    """The kernels E, G, J, H of the rows and tip (module docstring)."""
    g = ca.vertcat(*rows.values())
    T, sigma = ca.MX.sym("T", 3), ca.MX.sym("sigma")
    lam, mu = ca.MX.sym("lam", g.numel()), ca.MX.sym("mu", 3)
    objective = OBJECTIVE_SCALE * ca.sumsqr(tip - T)
    x = ca.vertcat(y, d)
    grad = ca.gradient(objective, x)
    if corridor is None:
        jac = ca.jacobian(ca.vertcat(g, tip), x)
        hess = ca.densify(ca.hessian(sigma * objective + ca.dot(lam, g) + ca.dot(mu, tip), x)[0])
    else:
        jac, hess = _corridor_derivatives(x, rows, tip, sigma * objective, lam, mu, corridor)
    base, names = [y, d, w, c], ["y", "d", "w", "c"]
    return {
        "E": ca.Function("E", base, [g, tip], names, ["g", "tip"]),
        "G": ca.Function("G", base + [T], [objective, grad[:ny], grad[ny:]], names + ["T"], ["obj", "grad_y", "grad_d"]),
        "J": ca.Function("J", base, [g, tip, ca.densify(jac[:, :ny]), ca.densify(jac[:, ny:])], names,
                         ["g", "tip", "jac_y", "jac_d"]),
        "H": ca.Function("H", base + [T, sigma, lam, mu], [hess[:ny, :ny], hess[:ny, ny:], hess[ny:, ny:]],
                         names + ["T", "sigma", "lam", "mu"], ["h_yy", "h_yd", "h_dd"]),
    }


def _corridor_derivatives(x, rows: dict, tip, objective, lam, mu, corridor) -> tuple:
    """d [g; tip] / dx and the Hessian of objective + lam^T g + mu^T tip, the corridor rows
    F(P_k) (P the backbone nodes) through the nodes' Jacobian J_P and the explicit dF/dp, d2F/dp2:
    rows dF(P_k)^T J_k; in the Hessian, F replaced by its second-order model about the nodes
    (exact at the point: J_P^T diag(lam_k d2F(P_k)) J_P + sum_k lam_k dF(P_k) . d2P_k). Differentiating F itself along every direction of x made the C 8x larger
    and the Hessian 4x slower (docs/design.md)."""
    points, parameters, (_, gradient_of, hessian_of) = corridor
    n, kinds = points.size2(), list(rows)
    a = sum(rows[k].numel() for k in kinds[: kinds.index("corridor")])
    others = ca.vertcat(*[rows[k] for k in kinds if k != "corridor"])
    flat = ca.vec(points)
    jac_all = ca.jacobian(ca.vertcat(others, tip, flat), x)
    m = others.numel()
    jac_points = jac_all[m + 3 :, :]
    grads = gradient_of(points, parameters)
    jac_corridor = ca.diagcat(*[grads[:, k].T for k in range(n)]) @ jac_points
    jac = ca.vertcat(jac_all[:a, :], jac_corridor, jac_all[a : m + 3, :])
    lam_c = lam[a : a + n]
    lam_others = ca.vertcat(lam[:a], lam[a + n :])
    # the corridor term as its second-order model about the nodes P0 (symbols, replaced by the
    # nodes after differentiation): the same Hessian, in the one forward-over-reverse sweep
    p0, g0, h0 = ca.MX.sym("P0", 3 * n), ca.MX.sym("dF0", 3 * n), ca.MX.sym("d2F0", 3, 3 * n)
    delta = flat - p0
    weights = ca.diagcat(*[lam_c[k] * h0[:, 3 * k : 3 * k + 3] for k in range(n)])
    model = ca.dot(g0 * ca.vec(ca.repmat(lam_c.T, 3, 1)), delta) + 0.5 * ca.bilin(weights, delta, delta)
    hess = ca.hessian(objective + ca.dot(lam_others, others) + ca.dot(mu, tip) + model, x)[0]
    hess = ca.substitute([hess], [p0, g0, h0], [flat, ca.vec(grads), hessian_of(points, parameters)])[0]
    return jac, ca.densify(hess)


def expanded_instruction_counts(kernels: TargetKernels) -> dict:
    """Instruction counts of E, J and H expanded to SX with CSE (the alternative measured and not
    taken: slow to build, too large to compile)."""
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
