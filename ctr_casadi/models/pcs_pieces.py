"""The pieces of the PCS model (``pcs.py``): one small SX Function per order that maps the state
at a piece's proximal corner to the state at its distal corner. They live apart from the model
because the order-4 piece and its stage predictor (Taylor-mode recurrences) are as long as the
model itself; ``pcs.py`` holds the model (layout, graph, solves), this module the pieces.

Every piece is ``(y, c, h, n[, a]) -> (y_next, phi2)``: y the state column (``StateMatrix``), c
the segment's parameters (``SegmentParameters``), h the piece length, n the internal force given
to the piece by the layout, a (paper formulation only) the moment about the base origin of the
loads beyond the proximal corner (eq. 6: m(r) = a - r x n). ``phi2`` is the largest phi^2 of the
exponentials the piece evaluated (their polynomial coefficients hold up to ``physics.PHI_MAX``).

Order 1 (the paper's scheme) and order 2 (midpoint strain): ``pcs.py``'s docstring.

Order 4 (n = the internal force at the piece midpoint; c also carries the force per length f):

* the strain at the two Gauss-Legendre points c_1,2 = 1/2 -+ sqrt(3)/6 of the piece, predicted
  by the Taylor series of the exact ODE from the proximal corner, written in the body frame so
  that R is not needed (x = [theta, tau, m_b = R^T m, n_b = R^T n, f_b = R^T f]):

      theta' = P tau,  tau' = g = (EI/GJ) kappa (ux cos th + uy sin th),
      m_b' = -u x m_b - e3 x n_b,  n_b' = -u x n_b - f_b,  f_b' = -u x f_b,

  its coefficients from Cauchy-product recurrences (one sin and one cos per tube per piece, the
  series of sin theta and cos theta from S' = C theta', C' = -S theta'); strain to order 5, torsion
  rates to order 4. Order 3 would keep the piece fourth order (a stage error d gives h d in the
  piece), but the higher terms make the stages practically exact: 5 pieces per section then
  meet 0.005 % J_e at the worst of the 24 loaded Table 2 cases (docs/pcs_order4.md);
* the piece motion is the fourth-order Magnus step on SE(3) with the two stage twists
  xi_i = (u_i, e3): Xi = h/2 (xi_1 + xi_2) + sqrt(3)/12 h^2 [xi_1, xi_2], i.e.

      omega = h/2 (u1 + u2) + sqrt(3)/12 h^2 u1 x u2     (a z component: the commutator)
      nu    = h e3 + sqrt(3)/12 h^2 (u1 - u2) x e3,

  and (R_piece, d_piece) = exp(Xi), one exact exponential (``physics.se3_exp``): the chain is a
  product of exact exponentials, and for constant strain it is the circular arc of orders 1, 2;
* the moment m_next = m - dp x n_mid + h^2/12 (t_next - t_0) x f, t = R e3 (the corrected
  trapezoid of int (s - s_mid) p' ds): exact for point loads (f = 0), O(h^5) per piece with f;
* theta and tau by the two-point Gauss (Runge-Kutta-Nystroem) rule with the stage torsion rates:
  tau_next = tau + h/2 (g1 + g2), theta_next = theta + P (h tau + h^2/2 sum (1 - c_i) g_i).

In the paper formulation the corners are fed back and the pieces get lumped corner forces, so
the order-4 piece treats its load as the constant n (no f in c): fourth order in point loads,
second order in distributed loads (see ``pcs.py``).

h = 0 gives y_next = y exactly at every order (every update is a multiple of h), and no piece
divides by h or by an angle, so derivatives stay finite on straight and zero-length pieces.
"""

from __future__ import annotations

import math

import casadi as ca

from ..layout.vectors import StateMatrix
from .physics import (SegmentParameters, arc_piece, bending_angle_squared, bending_curvature, se3_exp,
                      torsion_rate)

ORDERS = (1, 2, 4)
#: Gauss-Legendre points of a piece (fractions of h) and the Magnus-4 commutator weight.
GAUSS_POINTS = (0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0)
_COMMUTATOR = math.sqrt(3.0) / 12.0
#: Orders of the order-4 stage series: the strain and the torsion rates (module docstring).
STRAIN_SERIES_ORDER = 5
TORSION_RATE_SERIES_ORDER = 4


def segment_parameters(n_tubes: int, order: int, fed_back: bool) -> SegmentParameters:
    """The segment column a piece of ``order`` reads: order 4 with the moment carried also needs
    the force per length."""
    return SegmentParameters(n_tubes, with_force_per_length=order == 4 and not fed_back)


def piece_function(states: StateMatrix, order: int, fed_back: bool, name: str) -> ca.Function:
    """The piece of ``order`` (1, 2 or 4) as an SX Function (module docstring)."""
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
    parameters = segment_parameters(states.n_tubes, order, fed_back)
    y = ca.SX.sym("y", states.size)
    c = ca.SX.sym("c", parameters.size)
    h = ca.SX.sym("h")
    force = ca.SX.sym("n", 3)
    inputs, names = [y, c, h, force], ["y", "c", "h", "n"]
    if fed_back:
        about_origin = ca.SX.sym("a", 3)
        inputs.append(about_origin)
        names.append("a")
        moment = about_origin - ca.cross(y[states.position], force)  # eq. 6 with the fed-back corners
    else:
        moment = y[states.moment]
    step = _order4_step if order == 4 else _low_order_step
    y_next, phi2 = step(states, parameters, y, c, h, force, moment, order)
    return ca.Function(name, inputs, [y_next, phi2], names, ["y_next", "phi2"], {"cse": True})


def _low_order_step(states, parameters, y, c, h, force, moment, order):
    """Orders 1 and 2: one exact arc with the strain at the proximal corner (1) or at the
    midpoint predicted along half the proximal arc (2)."""
    ei, kappa, ratio, present = parameters.split(c)
    position, R = y[states.position], states.rotation(y)
    theta, tau = y[states.twist_angle], y[states.torsion]
    m_b = R.T @ moment
    u0 = bending_curvature(ei, kappa, theta, m_b)
    if order == 1:
        u_piece, theta_rate, tau_rate = u0, present * tau, torsion_rate(ratio, kappa, theta, u0)
        phi2 = bending_angle_squared(u_piece, h)
    else:
        # Predict the midpoint: half a piece along the proximal arc, half an Euler step. The
        # moment there in the midpoint frame, (R R_half)^T (m - (R d_half) x n), is written in
        # the proximal frame: R_half^T (m_b - d_half x R^T n).
        R_half, d_half = arc_piece(u0, 0.5 * h)
        theta_mid = theta + 0.5 * h * present * tau
        tau_mid = tau + 0.5 * h * torsion_rate(ratio, kappa, theta, u0)
        m_mid = R_half.T @ (m_b - ca.cross(d_half, R.T @ force))
        u_piece = bending_curvature(ei, kappa, theta_mid, m_mid)
        theta_rate, tau_rate = present * tau_mid, torsion_rate(ratio, kappa, theta_mid, u_piece)
        phi2 = ca.fmax(bending_angle_squared(u0, 0.5 * h), bending_angle_squared(u_piece, h))
    R_piece, d_piece = arc_piece(u_piece, h)
    step = R @ d_piece
    y_next = states.column(y[states.arc_length] + h, position + step, R @ R_piece, moment - ca.cross(step, force),
                           theta + h * theta_rate, tau + h * tau_rate)
    return y_next, phi2


def _order4_step(states, parameters, y, c, h, force, moment, order):
    """Order 4: Gauss-point stage strains, one Magnus-4 exponential on SE(3), the corrected
    moment and the Gauss-RKN torsion and angles (module docstring)."""
    ei, kappa, ratio, present = parameters.split(c)
    position, R = y[states.position], states.rotation(y)
    theta, tau = y[states.twist_angle], y[states.torsion]
    per_length = parameters.force_per_length(c) if parameters.with_force_per_length else ca.SX.zeros(3)
    # 1 / sum EI as a product: SX rewrites x * (1 / y) into x / y (a division per use); (2 / y) * 0.5
    # is the same number (a power-of-two scaling) and stays one division.
    inv_ei_sum = (2.0 / ca.sum1(ei)) * 0.5
    # The predictor's moments and forces are in the proximal frame and over sum EI, so the strain
    # is linear in them; n at the proximal corner is n_mid + h/2 f (n' = -f).
    ux, uy, rates = taylor_stage_series(
        theta, tau, (R.T @ moment) * inv_ei_sum, (R.T @ (force + 0.5 * h * per_length)) * inv_ei_sum,
        (R.T @ per_length) * inv_ei_sum, ei * kappa * inv_ei_sum, ratio * kappa, present)
    h_powers = [1, h]
    for _ in range(2, STRAIN_SERIES_ORDER + 1):
        h_powers.append(h_powers[-1] * h)  # products, not pow() calls in the C
    (sx, dx), (sy, dy) = gauss_sum_and_difference(ux, h_powers), gauss_sum_and_difference(uy, h_powers)
    g_sum, g_diff = (ca.vertcat(*v) for v in zip(*[
        gauss_sum_and_difference(g[: TORSION_RATE_SERIES_ORDER + 1], h_powers) for g in rates]))
    # Magnus-4 with u1 + u2 = (sx, sy), u1 - u2 = (dx, dy): u1 x u2 = -(u1 + u2) x (u1 - u2) / 2.
    h2 = h * h
    omega = ca.vertcat(0.5 * h * sx, 0.5 * h * sy, -0.5 * _COMMUTATOR * h2 * (sx * dy - sy * dx))
    nu = ca.vertcat(_COMMUTATOR * h2 * dy, -_COMMUTATOR * h2 * dx, h)
    R_piece, d_piece, phi2 = se3_exp(omega, nu)
    step, R_next = R @ d_piece, R @ R_piece
    # int (s - s_mid) p' ds = h^2/12 (t_next - t_0) + O(h^5), with n = n_mid - (s - s_mid) f
    moment_next = moment - ca.cross(step, force) + (h2 * (1.0 / 12.0)) * ca.cross(R_next[:, 2] - R[:, 2], per_length)
    tau_next = tau + 0.5 * h * g_sum
    # sum_i (1 - c_i) g_i = (g1 + g2)/2 + sqrt(3)/6 (g1 - g2)
    theta_next = theta + present * (h * tau + 0.5 * h2 * (0.5 * g_sum + (math.sqrt(3.0) / 6.0) * g_diff))
    y_next = states.column(y[states.arc_length] + h, position + step, R_next, moment_next, theta_next, tau_next)
    return y_next, phi2


# --- the order-4 stage predictor ---------------------------------------------------------------
def _product(a, b, k):
    """k-th Taylor coefficient of the product of two series (lists of coefficients)."""
    return sum(a[j] * b[k - j] for j in range(k + 1))


def _cross_in_plane(ux, uy, v, k):
    """k-th coefficient of [ux, uy, 0] x v (series)."""
    return [_product(uy, v[2], k), -_product(ux, v[2], k), _product(ux, v[1], k) - _product(uy, v[0], k)]


def taylor_stage_series(theta, tau, m_b, n_b, f_b, weights, ratio_kappa, present, order=STRAIN_SERIES_ORDER):
    """Taylor coefficients in sigma (arc length from the proximal corner) of the strain [ux, uy]
    and of the torsion rates g_i along the exact ODE of the module docstring, to ``order``.

    m_b, n_b, f_b: the moment, the internal force and the force per length at the corner in its
    frame, over sum EI; weights: EI_i kappa_i / sum EI. Returns ([ux_k], [uy_k], [[g_i,k]])."""
    nt = theta.shape[0]
    th, ta = [[theta[i]] for i in range(nt)], [[tau[i]] for i in range(nt)]
    sin, cos = [[ca.sin(theta[i])] for i in range(nt)], [[ca.cos(theta[i])] for i in range(nt)]
    m, n, f = ([[v[j]] for j in range(3)] for v in (m_b, n_b, f_b))
    ux, uy, g = [], [], [[] for _ in range(nt)]
    for k in range(order + 1):
        # The strain and the torsion rates at order k, from the series of the state up to k.
        ux.append(m[0][k] - sum(weights[i] * sin[i][k] for i in range(nt)))
        uy.append(m[1][k] + sum(weights[i] * cos[i][k] for i in range(nt)))
        for i in range(nt):
            g[i].append(ratio_kappa[i] * (_product(ux, cos[i], k) + _product(uy, sin[i], k)))
        if k == order:
            break
        inv = 1.0 / (k + 1)  # x_{k+1} = [x']_k / (k + 1)
        for i in range(nt):
            th[i].append(present[i] * ta[i][k] * inv)
            ta[i].append(g[i][k] * inv)
            rate = [(j + 1) * th[i][j + 1] for j in range(k + 1)]  # theta' to order k
            sin[i].append(sum(rate[j] * cos[i][k - j] for j in range(k + 1)) * inv)
            cos[i].append(-sum(rate[j] * sin[i][k - j] for j in range(k + 1)) * inv)
        um, un, uf = (_cross_in_plane(ux, uy, v, k) for v in (m, n, f))
        m_rate = [n[1][k] - um[0], -n[0][k] - um[1], -um[2]]  # -u x m_b - e3 x n_b
        for j in range(3):
            m[j].append(m_rate[j] * inv)
            n[j].append((-un[j] - f[j][k]) * inv)
            f[j].append(-uf[j] * inv)
    return ux, uy, g


def gauss_sum_and_difference(series, h_powers):
    """(q(c_1 h) + q(c_2 h), q(c_1 h) - q(c_2 h)) of q = sum_k series[k] sigma^k: fixed linear
    combinations of the coefficients (h_powers[k] = h^k)."""
    total, difference = 2 * series[0], 0
    for k in range(1, len(series)):
        c1, c2 = GAUSS_POINTS[0] ** k, GAUSS_POINTS[1] ** k
        total = total + series[k] * h_powers[k] * (c1 + c2)
        difference = difference + series[k] * h_powers[k] * (c1 - c2)
    return total, difference
