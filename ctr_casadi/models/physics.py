"""Physics shared by the models: the constitutive (bending) law of the tube stack, the torsion
equation, the initial state at the base and the distal boundary conditions, in the Bishop frame
of docs/conventions.md, and the exact exponentials (constant-strain arcs, rotations, SE(3)
twists) the PCS and PCC models are made of, with polynomial coefficients valid up to the piece
angle ``PHI_MAX``.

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
    """Layout of one segment's parameter column: what the tubes present contribute there, and,
    with ``with_force_per_length``, the segment's distributed force per length f (base frame,
    n'(s) = -f): a piece whose internal force varies along it (PCS order 4) needs f itself."""

    n_tubes: int
    with_force_per_length: bool = False

    @property
    def size(self) -> int:
        return 4 * self.n_tubes + (3 if self.with_force_per_length else 0)

    def column(self, segment, tubes):
        """[present EI (n), curved kappa (n), present EI/GJ (n), present (n)(, f (3))] of a
        ``layout.Segment`` for ``layout.SymbolicTubes``."""
        n = self.n_tubes
        ei, gj = tubes.bending_stiffness, tubes.torsional_stiffness
        return ca.vertcat(
            *[segment.present[i] * ei[i] for i in range(n)],
            *[segment.curved[i] * tubes.precurvature[i] for i in range(n)],
            *[segment.present[i] * ei[i] / gj[i] for i in range(n)],
            *segment.present,
            *([segment.force_per_length] if self.with_force_per_length else []),
        )

    def split(self, c):
        """(EI, kappa, EI/GJ, present) of a column, each n entries."""
        n = self.n_tubes
        return c[0:n], c[n : 2 * n], c[2 * n : 3 * n], c[3 * n : 4 * n]

    def force_per_length(self, c):
        """f (3) of a column built ``with_force_per_length``."""
        if not self.with_force_per_length:
            raise ValueError("this segment layout does not carry the force per length")
        return c[4 * self.n_tubes : 4 * self.n_tubes + 3]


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


# --- exact exponentials with polynomial coefficients ---------------------------------------
#: Bound on the bending angle phi of every exponential a piece evaluates. The coefficients a, b, c
#: of Rodrigues' formula and of the SE(3) V-matrix are entire functions of x = phi^2, and below
#: they are polynomials in x fitted on [0, PHI_MAX^2]: there they equal sin(phi)/phi,
#: (1 - cos phi)/phi^2 and (phi - sin phi)/phi^3 to <= 3.2e-16 relative (tests/models/
#: test_pcs_order4.py). Beyond the bound they degrade smoothly (2e-13 at 2.5 rad, 2e-10 at 3 rad,
#: 1e-7 at 4 rad) and nothing is clamped: the models report the largest piece angle
#: (``max_piece_angle``) so that a solve can say a piece was too long. 2 rad is more than any
#: piece of the loaded Table 2 cases needs at 2 pieces per section (1.76 rad).
PHI_MAX = 2.0

# Chebyshev interpolants on x in [0, 4] (mpmath.chebyfit, 50 digits, rounded to double) of
# (f(x) - f0 - f1 x) / x^2, with f0, f1 the exact first Taylor coefficients: so the value AND the
# derivative at phi = 0 are exact (straight pieces differentiate exactly), and the highest
# coefficients are far smaller than the truncated Taylor series would need (degree 9, 8, 8
# instead of 12, 11, 11 for the same accuracy). Horner's rule: no sqrt, no division, no sin/cos,
# no if_else, so every derivative is a polynomial too.
SINC_COEFFICIENTS = (1.0, -0.16666666666666666, 0.008333333333333333, -0.0001984126984126972,
                     2.755731922392215e-06, -2.5052108372685434e-08, 1.605904258268222e-10,
                     -7.647096730479875e-13, 2.809471726919019e-15, -7.913276248446616e-18)
COSC_COEFFICIENTS = (0.5, -0.041666666666666664, 0.001388888888888888, -2.480158730156776e-05,
                     2.7557319216165826e-07, -2.087675581379491e-09, 1.1470661601524293e-11,
                     -4.776388571536204e-14, 1.505422221258778e-16)
SINC3_COEFFICIENTS = (0.16666666666666666, -0.008333333333333333, 0.00019841269841269839,
                      -2.7557319223976562e-06, 2.5052108381708224e-08, -1.605904327633413e-10,
                      7.647123638701071e-13, -2.809983297135878e-15, 7.951166172288212e-18)


def horner(x, coefficients):
    """sum_k coefficients[k] x^k (SX/MX/float)."""
    result = coefficients[-1]
    for c in reversed(coefficients[:-1]):
        result = result * x + c
    return result


def sinc_of_square(x2):
    """sin(x) / x as a function of x^2 (SX/MX/float), valid for x^2 <= PHI_MAX^2."""
    return horner(x2, SINC_COEFFICIENTS)


def cosc_of_square(x2):
    """(1 - cos x) / x^2 as a function of x^2, valid for x^2 <= PHI_MAX^2."""
    return horner(x2, COSC_COEFFICIENTS)


def sinc3_of_square(x2):
    """(x - sin x) / x^3 as a function of x^2, valid for x^2 <= PHI_MAX^2."""
    return horner(x2, SINC3_COEFFICIENTS)


def bending_angle_squared(u_xy, h):
    """phi^2 = |u h|^2 of the in-plane arc of ``arc_piece`` (the same expression, so that CSE
    shares it when a piece reports its angle)."""
    vx, vy = u_xy[0] * h, u_xy[1] * h
    return vx * vx + vy * vy


def arc_piece(u_xy, h):
    """Exact constant-curvature piece of the Bishop frame: (rotation, displacement) in the frame
    of its proximal corner, for bending strain [ux, uy, 0] over length h.

    With v = u h, phi^2 = |v|^2, a = sin(phi)/phi, b = (1 - cos phi)/phi^2 (polynomials in phi^2):
    R = I + a [v]x + b (v v^T - phi^2 I) (Rodrigues, [v]x^2 written out: v_z = 0), and
    d = h a e3 + h b [vy, -vx, 0] (the integral of R(s) e3 over the piece).
    """
    vx, vy = u_xy[0] * h, u_xy[1] * h
    phi2 = bending_angle_squared(u_xy, h)
    a, b = sinc_of_square(phi2), cosc_of_square(phi2)
    bxy = b * vx * vy
    rotation = ca.blockcat([
        [1 - b * vy * vy, bxy, a * vy],
        [bxy, 1 - b * vx * vx, -a * vx],
        [-a * vy, a * vx, 1 - b * phi2],
    ])
    displacement = ca.vertcat(h * b * vy, -h * b * vx, h * a)
    return rotation, displacement


def _rodrigues(omega, phi2, a, b):
    """I + a [w]x + b (w w^T - phi^2 I) for a general rotation vector w."""
    wx, wy, wz = omega[0], omega[1], omega[2]
    bxy, bxz, byz = b * wx * wy, b * wx * wz, b * wy * wz
    return ca.blockcat([
        [1 + b * (wx * wx - phi2), bxy - a * wz, bxz + a * wy],
        [bxy + a * wz, 1 + b * (wy * wy - phi2), byz - a * wx],
        [bxz - a * wy, byz + a * wx, 1 + b * (wz * wz - phi2)],
    ])


def rotation_exp(omega):
    """exp([omega]x) (Rodrigues, polynomial coefficients) and phi^2 = |omega|^2 <= PHI_MAX^2."""
    phi2 = ca.dot(omega, omega)
    return _rodrigues(omega, phi2, sinc_of_square(phi2), cosc_of_square(phi2)), phi2


def se3_exp(omega, nu):
    """The exponential of the twist (omega, nu) of SE(3): (R, V nu, phi^2) with R = exp([omega]x),
    V = I + b [w]x + c [w]x^2, b = (1 - cos phi)/phi^2, c = (phi - sin phi)/phi^3."""
    phi2 = ca.dot(omega, omega)
    a, b, c = sinc_of_square(phi2), cosc_of_square(phi2), sinc3_of_square(phi2)
    # [w]x^2 nu = w (w . nu) - phi^2 nu
    displacement = nu + b * ca.cross(omega, nu) + c * (omega * ca.dot(omega, nu) - phi2 * nu)
    return _rodrigues(omega, phi2, a, b), displacement, phi2
