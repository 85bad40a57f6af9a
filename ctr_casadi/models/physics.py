"""Physics shared by the models: the constitutive (bending) law of the tube stack, the torsion
equation, the initial state at the base and the distal boundary conditions, in the Bishop frame
of docs/conventions.md, and the exact constant-strain arc the PCS and PCC models are made of.

With R the Bishop frame, m the internal moment (base frame) and theta_i, tau_i tube i's angle and
torsion (no pre-torsion, constant precurvature), the tubes share the bending curvature

    [ux, uy] = (sum_i EI_i u*_i + (R^T m)_xy) / sum_i EI_i,    u*_i = kappa_i [-sin th_i, cos th_i]
    tau_i'   = (EI_i / GJ_i) kappa_i (ux cos th_i + uy sin th_i),   th_i' = tau_i

summed over the tubes present; on a segment these weights are the columns of
``SegmentParameters``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..layout.vectors import StateMatrix


def skew(v):
    """The cross-product matrix [v]x of a 3-vector (SX/MX/DM)."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


@dataclass(frozen=True)
class SegmentParameters:
    """Layout of one segment's parameter column: what the tubes present contribute there."""

    n_tubes: int

    @property
    def size(self) -> int:
        return 4 * self.n_tubes

    def column(self, segment, tubes):
        """[present EI (n), curved kappa (n), present EI/GJ (n), present (n)] of a
        ``layout.Segment`` for ``layout.SymbolicTubes``."""
        n = self.n_tubes
        ei, gj = tubes.bending_stiffness, tubes.torsional_stiffness
        return ca.vertcat(
            *[segment.present[i] * ei[i] for i in range(n)],
            *[segment.curved[i] * tubes.precurvature[i] for i in range(n)],
            *[segment.present[i] * ei[i] / gj[i] for i in range(n)],
            *segment.present,
        )

    def split(self, c):
        """(EI, kappa, EI/GJ, present) of a column, each n entries."""
        n = self.n_tubes
        return c[0:n], c[n : 2 * n], c[2 * n : 3 * n], c[3 * n : 4 * n]


def bending_curvature(ei, kappa, theta, bishop_moment):
    """[ux, uy]: the moment balance of the tubes present (module docstring); ``bishop_moment``
    is R^T m (at least its first two entries)."""
    ei_sum = ca.sum1(ei)
    ux = (ca.dot(ei * kappa, -ca.sin(theta)) + bishop_moment[0]) / ei_sum
    uy = (ca.dot(ei * kappa, ca.cos(theta)) + bishop_moment[1]) / ei_sum
    return ca.vertcat(ux, uy)


def torsion_rate(ratio, kappa, theta, u_xy):
    """tau_i' = (EI_i / GJ_i) kappa_i (ux cos th_i + uy sin th_i) (``ratio`` = present EI/GJ)."""
    return ratio * kappa * (u_xy[0] * ca.cos(theta) + u_xy[1] * ca.sin(theta))


def initial_state(states: StateMatrix, alpha, beta, tau0, m0):
    """The state at s = 0: base frame, moment m0, and theta_i(0) = alpha_i + beta_i tau_i(0)
    (the transmission through the actuation unit twists, paper eq. 22)."""
    return states.column(0, ca.DM.zeros(3), ca.DM.eye(3), m0, alpha + beta * tau0, tau0)


def distal_moment_error(R_tip, moment_tip, tip_moment):
    """R^T (m - M_tip) at the tip: zero when the internal moment meets the applied tip moment."""
    return R_tip.T @ (moment_tip - tip_moment)


def distal_torsion_target(R_tip, tip_moment, torsional_stiffness, n_tubes: int):
    """tau_i(l_i) demanded by the tip moment: only the robot tip carries a moment, and its axial
    part loads the innermost tube."""
    return ca.vertcat((R_tip.T @ tip_moment)[2] / torsional_stiffness[0], ca.DM.zeros(n_tubes - 1))


# --- the exact constant-strain arc --------------------------------------------------------
#: Below this value of phi^2 (phi = |u| h, the bending angle of a piece) the sinc function uses
#: its Taylor series; the remainder of the series there is < 3e-18, and the exact branch at the
#: threshold has no cancellation (1 - cos is written as 2 sin^2).
SINC_TAYLOR_BELOW = 1e-2


def sinc_of_square(x2):
    """sin(x) / x as a function of x^2 (SX/MX/float): exact, NaN-free at x = 0, derivatives too.

    The exact branch never sees x2 = 0 (its argument is replaced by 1 there), so algorithmic
    derivatives of the unused branch stay finite and ``if_else`` does not mix a NaN in.
    """
    small = x2 < SINC_TAYLOR_BELOW
    safe = ca.if_else(small, 1.0, x2)
    x = ca.sqrt(safe)
    exact = ca.sin(x) / x
    taylor = 1 - x2 / 6 * (1 - x2 / 20 * (1 - x2 / 42 * (1 - x2 / 72)))
    return ca.if_else(small, taylor, exact)


def arc_piece(u_xy, h):
    """Exact constant-curvature piece of the Bishop frame: (rotation, displacement) in the frame
    of its proximal corner, for bending strain [ux, uy, 0] over length h.

    R = I + a [v]x + b [v]x^2 with v = u h, a = sinc(phi), b = (1 - cos phi)/phi^2 = sinc(phi/2)^2/2;
    d = h a e3 + h^2 b [uy, -ux, 0]  (integral of R(s) e3 over the piece).
    """
    ux, uy = u_xy[0], u_xy[1]
    phi2 = (ux * ux + uy * uy) * h * h
    a = sinc_of_square(phi2)
    b = 0.5 * sinc_of_square(phi2 / 4) ** 2
    v = ca.vertcat(ux * h, uy * h, 0)
    vx = skew(v)
    rotation = ca.SX.eye(3) + a * vx + b * (vx @ vx)
    displacement = ca.vertcat(h * h * b * uy, -h * h * b * ux, h * a)
    return rotation, displacement
