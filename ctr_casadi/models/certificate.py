"""The stability certificate of a model's root (``numerics.certificate``) on the model's own graph:
the Jacobi fields are the derivatives of the graph's ``states`` output at every node with respect
to the unknowns z (one CasADi Jacobian of the graph; no second copy of the physics).

The coordinates of the equilibrium and their momenta, at each node (Bishop frame R, internal
moment m in the base frame, tube angles theta_i and torsions tau_i of docs/conventions.md):

    coordinate                          momentum                    ends at
    phi_x, phi_y  (R^T dR = [phi]x)      (R^T dm)_x, (R^T dm)_y      the robot tip l_1
    psi_i = phi_z + dtheta_i             GJ_i dtau_i                 tube i's tip l_i

psi_i is the rotation of tube i's material frame (the Bishop frame turns by phi_z about its
tangent, the tube by dtheta_i relative to it); the base position and frame are clamped at s = 0
and each tube's angle at its base s = -beta_i (theta_i(0) = alpha_i + beta_i tau_i(0)), so every
dz is a Jacobi field of the clamped base. With dead loads the internal force n(s) is fixed, so
positions are not coordinates (the loads' potential is an integral of the tangent). For the
unknown order z = [m_xy(0)/sum EI, tau(0), ...], U(0+) ~ diag(s, s, beta_i + s) has det > 0.

PCS "shooting" has one more unknown, m_z(0) / sum EI, which the exact rod ties to the torsions
(m_z = sum GJ tau): its fields are taken on that relation, dz_{n+2} = sum GJ_i dtau_i(0) / sum EI.
The PCS "paper" formulation (corner positions as unknowns) has no certificate here.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..numerics.certificate import Certificate, certify

#: The arc length within which a node is at a tube's tip, relative to the robot length.
END_TOLERANCE = 1e-9


def jacobi_expressions(model, z, q, w, p):
    """(states, d [residual; vec(states)] / dz) of the model's graph at symbols (z, q, w, p), both
    dense: one forward sweep over the few z directions gives the shooting Jacobian (the first
    n_unknowns rows) and the Jacobi fields (the rest, node after node: vec is column-major)."""
    out = model.graph.call({"z": z, "q": q, "w": w, "p": p})
    stacked = ca.vertcat(out["residual"], ca.vec(out["states"]))
    return ca.densify(out["states"]), ca.densify(ca.jacobian(stacked, z))


def states_jacobian_function(model) -> ca.Function:
    """(z, q, w, p) -> (states, jacobian = d [residual; vec(states)] / dz), dense (built once per
    model, forward mode: ``jacobi_expressions``)."""
    if "_states_jacobian_function" not in model.__dict__:
        graph = model.graph
        z, q, w, p = (ca.MX.sym(graph.name_in(k), graph.sparsity_in(k)) for k in range(4))
        model.__dict__["_states_jacobian_function"] = ca.Function(
            model.name + "_states_jacobian", [z, q, w, p], list(jacobi_expressions(model, z, q, w, p)),
            ["z", "q", "w", "p"], ["states", "jacobian"])
    return model.__dict__["_states_jacobian_function"]


def evaluate_states_jacobian(model, z, q, w, p):
    """(states (rows, nodes), d_states (rows * nodes, n_z), shooting Jacobian (n_z, n_z)) as numpy
    arrays: ``states_jacobian_function`` evaluated into numpy memory (a fresh CasADi buffer per
    call, so threads may share the model; no DM conversion)."""
    f = states_jacobian_function(model)
    buffer, evaluate = f.buffer()
    inputs = [np.ascontiguousarray(np.asarray(v, dtype=float).ravel()) for v in (z, q, w, p)]
    outputs = [np.empty(f.size_out(k)[::-1]) for k in range(2)]  # column-major: the transposes
    for k, array in enumerate(inputs):
        buffer.set_arg(k, memoryview(array))
    for k, array in enumerate(outputs):
        buffer.set_res(k, memoryview(array))
    evaluate()
    states, jacobian = outputs[0].T, outputs[1].T
    n_z = model.n_unknowns
    return states, jacobian[n_z:], jacobian[:n_z]


def _stiffness(model, p):
    """(EI, GJ, lengths) of the tubes from a numeric design vector."""
    tubes = model.design_layout.split(np.asarray(p, dtype=float).ravel())
    ei = np.array([float(v) for v in tubes.bending_stiffness])
    gj = np.array([float(v) for v in tubes.torsional_stiffness])
    return ei, gj, np.array([float(v) for v in tubes.length])


def field_basis(model, p) -> np.ndarray | None:
    """(n_unknowns, n + 2): the unknown directions the fields are taken on (module docstring),
    or None for a model whose unknowns are not base values (PCS "paper")."""
    n, nz = model.n_tubes, model.n_unknowns
    if nz == n + 2:
        return np.eye(nz)
    if nz == n + 3 and getattr(model, "formulation", "shooting") == "shooting":
        ei, gj, _ = _stiffness(model, p)
        return np.vstack([np.eye(n + 2), np.concatenate([[0.0, 0.0], gj / ei.sum()])])
    return None


def jacobi_fields(model, z, q, w, p, evaluated=None):
    """(arc length (K,), U (K, m, m), P (K, m, m), ends (m,), names): the Jacobi fields at the
    nodes with the momentum scaled to the coordinates' units by sum EI / l_1; None if the model
    has no certificate (``field_basis``). ``evaluated``: (states, d_states) already computed
    (``evaluate_states_jacobian``, or the compiled library's ``states_jacobian`` role)."""
    basis = field_basis(model, p)
    if basis is None:
        return None
    n, layout = model.n_tubes, model.state_layout
    states, jac = evaluated if evaluated is not None else evaluate_states_jacobian(model, z, q, w, p)[:2]
    rows, columns = states.shape
    d_states = (jac @ basis).reshape(columns, rows, -1)  # vec() is column-major: node after node
    ei, gj, lengths = _stiffness(model, p)
    q = np.asarray(q, dtype=float).ravel()
    ends = np.concatenate([[lengths[0] - q[n]] * 2, lengths - q[n:]])
    scale = ei.sum() / ends[0]
    frame = states[layout.frame].T.reshape(columns, 3, 3).transpose(0, 2, 1)  # column-major 3 x 3
    d_frame = d_states[:, layout.frame, :].reshape(columns, 3, 3, -1).transpose(0, 2, 1, 3)
    body = np.einsum("kji,kjlc->kilc", frame, d_frame)  # R^T dR = [phi]x per field c
    phi = np.stack([body[:, 2, 1], body[:, 0, 2], body[:, 1, 0]], axis=1)
    moment = np.einsum("kji,kjc->kic", frame, d_states[:, layout.moment, :])
    U = np.concatenate([phi[:, :2], phi[:, 2:3] + d_states[:, layout.twist_angle, :]], axis=1)
    P = np.concatenate([moment[:, :2], gj[None, :, None] * d_states[:, layout.torsion, :]], axis=1) / scale
    names = ["bending about x_B", "bending about y_B"] + [f"tube {i}" for i in range(n)]
    return states[layout.arc_length].ravel(), U, P, ends, names


def certificate(model, z, q, w, p, evaluated=None) -> Certificate | None:
    """The certificate of unknowns z (a root) of ``model`` at (q, w, p); None without one, and
    None under a tip moment: a dead moment is not conservative, outside the theorem (the det-sign
    test alone judges then). ``evaluated``: as for ``jacobi_fields``."""
    tip_moment = np.asarray(w, dtype=float).ravel()[model.load_layout.tip_moment]
    if np.any(tip_moment != 0):
        return None
    fields = jacobi_fields(model, z, q, w, p, evaluated)
    if fields is None:
        return None
    arc_length, U, P, ends, names = fields
    return certify(arc_length, U, P, ends, names, tolerance=END_TOLERANCE * ends[0])


def judge_functions(model):
    """(jacobian_function, certificate_function) of (z, q, w, p) for ``numerics.stability.judge``
    that share one forward sweep (``evaluate_states_jacobian``) at the same (z, q, w, p): the
    certificate then costs the judgement only its numpy part."""
    last = {}

    def evaluated(z, q, w, p):
        key = tuple(np.asarray(v, dtype=float).tobytes() for v in (z, q, w, p))
        if last.get("key") != key:
            last["key"], last["value"] = key, evaluate_states_jacobian(model, z, q, w, p)
        return last["value"]

    def jacobian_function(z, q, w, p):
        return evaluated(z, q, w, p)[2]

    def certificate_function(z, q, w, p):
        return certificate(model, z, q, w, p, evaluated(z, q, w, p)[:2])

    return jacobian_function, certificate_function
