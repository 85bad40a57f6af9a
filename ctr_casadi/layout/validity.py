"""ONE symbolic input validator for every path (the Python encode, the batch, the generated C).

``validity_function(n_tubes, point_force_slots)`` is an SX Function

    validity(q, w, p) -> invalid_input_bits      (1x1, an integer-valued double, 0 = valid)

that encodes the rules of ``Tube``, ``Robot``, ``Actuation.validate_for`` and ``Loads.validate_for``
as a bitmask (``InvalidInput``). Each rule is a 0/1 expression; the bits are distinct powers of two,
so their sum is the bitwise OR (exact in a double). The comparisons are the Python checks'
operations in the same order, so the C and Python answers agree at the 1e-12 tolerance boundary.

    bit  value  name                        set when
    0    1      BETA_NEGATIVE               some beta_i < 0
    1    2      BETA_ORDER                  some beta_i < beta_{i+1} - 1e-12
    2    4      TIP_ORDER                   some l_i < l_{i+1} - 1e-12, l_i = (Ls_i + Lc_i) - beta_i
    3    8      EXPOSED_LENGTH              l_n <= 0, or an inner l_i <= 0 behind l_{i+1}
    4    16     POINT_FORCE_LOCATION        some slot's s outside [0, l_1] (an unused slot is s = 0)
    5    32     NONFINITE_Q                 some q entry is NaN or +-inf
    6    64     NONFINITE_W                 some w entry is NaN or +-inf
    7    128    NONFINITE_P                 some p entry is NaN or +-inf
    8    256    INNER_DIAMETER_NEGATIVE     some ID_i < 0
    9    512    OUTER_DIAMETER_NONPOSITIVE  some OD_i <= 0
    10   1024   DIAMETER_ORDER              some ID_i >= OD_i
    11   2048   LENGTH_NEGATIVE             some Ls_i < 0 or Lc_i < 0
    12   4096   ZERO_LENGTH                 some Ls_i + Lc_i <= 0
    13   8192   YOUNGS_MODULUS              some E_i <= 0
    14   16384  SHEAR_MODULUS               some G_i <= 0
    15   32768  DENSITY_NEGATIVE            some rho_i < 0
    16   65536  NESTING                     some OD_i >= ID_{i+1}

Every slot's location is checked, whatever its force, as ``Loads.validate_for`` does: a slot's s
cuts a segment of the layout, so an s beyond l_1 with zero force still leaves a segment without
tubes. A NaN makes every comparison false, so it sets its NONFINITE bit (``fabs(x) < inf`` is
false exactly for NaN and +-inf) and may leave the rule bits that read it clear. Do not compile
with -ffast-math: it lets the compiler assume there is no NaN or inf.
"""

from __future__ import annotations

import enum
import threading

import casadi as ca

from ..description.robot import LENGTH_TOLERANCE, TUBE_PARAMETERS
from .vectors import DesignVector, LoadVector


class InvalidInput(enum.IntFlag):
    """Bits of the ``invalid_input_bits`` output (the module docstring has the table). ABI: never renumber."""

    BETA_NEGATIVE = 1 << 0
    BETA_ORDER = 1 << 1
    TIP_ORDER = 1 << 2
    EXPOSED_LENGTH = 1 << 3
    POINT_FORCE_LOCATION = 1 << 4
    NONFINITE_Q = 1 << 5
    NONFINITE_W = 1 << 6
    NONFINITE_P = 1 << 7
    INNER_DIAMETER_NEGATIVE = 1 << 8
    OUTER_DIAMETER_NONPOSITIVE = 1 << 9
    DIAMETER_ORDER = 1 << 10
    LENGTH_NEGATIVE = 1 << 11
    ZERO_LENGTH = 1 << 12
    YOUNGS_MODULUS = 1 << 13
    SHEAR_MODULUS = 1 << 14
    DENSITY_NEGATIVE = 1 << 15
    NESTING = 1 << 16


#: One line per bit: error messages, the CLI and the controller header.
REASONS = {
    InvalidInput.BETA_NEGATIVE: "beta must be >= 0 (a tube base cannot be in front of the base plate)",
    InvalidInput.BETA_ORDER: "beta must be non-increasing from the innermost tube out",
    InvalidInput.TIP_ORDER: "tube tips l = L - beta must be non-increasing from the innermost tube out",
    InvalidInput.EXPOSED_LENGTH: "the outermost tube's tip must lie beyond the base plate",
    InvalidInput.POINT_FORCE_LOCATION: "a point-force location s is outside the exposed robot [0, l_1]",
    InvalidInput.NONFINITE_Q: "the actuation q has a NaN or infinite entry",
    InvalidInput.NONFINITE_W: "the load vector w has a NaN or infinite entry",
    InvalidInput.NONFINITE_P: "the design vector p has a NaN or infinite entry",
    InvalidInput.INNER_DIAMETER_NEGATIVE: "a tube's inner_diameter is < 0",
    InvalidInput.OUTER_DIAMETER_NONPOSITIVE: "a tube's outer_diameter is <= 0",
    InvalidInput.DIAMETER_ORDER: "a tube's inner_diameter is >= its outer_diameter",
    InvalidInput.LENGTH_NEGATIVE: "a tube's straight_length or curved_length is < 0",
    InvalidInput.ZERO_LENGTH: "a tube has zero length (straight_length + curved_length <= 0)",
    InvalidInput.YOUNGS_MODULUS: "a tube's youngs_modulus is <= 0",
    InvalidInput.SHEAR_MODULUS: "a tube's shear_modulus is <= 0",
    InvalidInput.DENSITY_NEGATIVE: "a tube's density is < 0",
    InvalidInput.NESTING: "tubes do not nest (outer_diameter of tube i >= inner_diameter of tube i+1)",
}


def _any(conditions) -> ca.SX:
    """0/1: at least one of ``conditions`` (each 0/1) holds (0 for none)."""
    out = ca.SX(0)
    for condition in conditions:
        out = ca.logic_or(out, condition)
    return out


def _nonfinite(x: ca.SX) -> ca.SX:
    """0/1: some entry of x is NaN or +-inf."""
    return _any(ca.logic_not(ca.fabs(x[k]) < ca.inf) for k in range(x.numel()))


def validity_expressions(q: ca.SX, w: ca.SX, p: ca.SX, n_tubes: int, point_force_slots: int) -> dict:
    """{InvalidInput bit: 0/1 SX expression} for symbolic q, w, p."""
    n, tol = n_tubes, LENGTH_TOLERANCE
    tubes = DesignVector(n).split(p)
    ID, OD, Ls, Lc = tubes.inner_diameter, tubes.outer_diameter, tubes.straight_length, tubes.curved_length
    L = tubes.length  # straight + curved, as Tube.length
    beta = [q[n + i] for i in range(n)]
    tips = [L[i] - beta[i] for i in range(n)]  # as Actuation.tip_arc_lengths
    point_s = LoadVector(n, point_force_slots).split(w).point_s
    B = InvalidInput
    return {
        B.BETA_NEGATIVE: _any(b < 0 for b in beta),
        B.BETA_ORDER: _any(beta[i] < beta[i + 1] - tol for i in range(n - 1)),
        B.TIP_ORDER: _any(tips[i] < tips[i + 1] - tol for i in range(n - 1)),
        B.EXPOSED_LENGTH: _any(ca.logic_and(tips[i] <= 0, 1 if i == n - 1 else tips[i] < tips[i + 1] - tol)
                               for i in range(n)),
        # not (0 <= s <= l_1): a NaN location counts as outside, as in Python
        B.POINT_FORCE_LOCATION: _any(ca.logic_not(ca.logic_and(0 <= point_s[j], point_s[j] <= tips[0]))
                                     for j in range(point_force_slots)),
        B.NONFINITE_Q: _nonfinite(q),
        B.NONFINITE_W: _nonfinite(w),
        B.NONFINITE_P: _nonfinite(p),
        B.INNER_DIAMETER_NEGATIVE: _any(d < 0 for d in ID),
        B.OUTER_DIAMETER_NONPOSITIVE: _any(d <= 0 for d in OD),
        B.DIAMETER_ORDER: _any(ID[i] >= OD[i] for i in range(n)),
        B.LENGTH_NEGATIVE: _any(ca.logic_or(Ls[i] < 0, Lc[i] < 0) for i in range(n)),
        B.ZERO_LENGTH: _any(length <= 0 for length in L),
        B.YOUNGS_MODULUS: _any(e <= 0 for e in tubes.youngs_modulus),
        B.SHEAR_MODULUS: _any(g <= 0 for g in tubes.shear_modulus),
        B.DENSITY_NEGATIVE: _any(rho < 0 for rho in tubes.density),
        B.NESTING: _any(OD[i] >= ID[i + 1] for i in range(n - 1)),
    }


_CACHE: dict = {}
_LOCK = threading.Lock()


def validity_function(n_tubes: int, point_force_slots: int) -> ca.Function:
    """The SX Function ``validity(q, w, p) -> invalid_input_bits`` (module docstring), cached."""
    key = (int(n_tubes), int(point_force_slots))
    with _LOCK:
        if key not in _CACHE:
            _CACHE[key] = _build(*key)
        return _CACHE[key]


def _build(n: int, k: int) -> ca.Function:
    q = ca.SX.sym("q", 2 * n)
    w = ca.SX.sym("w", LoadVector(n, k).size)
    p = ca.SX.sym("p", len(TUBE_PARAMETERS) * n)
    terms = validity_expressions(q, w, p, n, k)
    bits = sum(int(bit) * ca.if_else(expr, 1, 0) for bit, expr in terms.items())
    return ca.Function(f"validity_{n}_{k}", [q, w, p], [bits], ["q", "w", "p"], ["invalid_input_bits"])


def invalid_bits(q, w, p, n_tubes: int, point_force_slots: int) -> InvalidInput:
    """The one validator on numeric (q, w, p)."""
    return InvalidInput(int(float(validity_function(n_tubes, point_force_slots)(q, w, p))))


def reasons(bits) -> list[str]:
    """One line per set bit, in bit order: ``NAME: rule``."""
    bits = InvalidInput(int(bits))
    return [f"{bit.name}: {REASONS[bit]}" for bit in InvalidInput if bit in bits]


def check_encoded(q, w, p, n_tubes: int, point_force_slots: int) -> None:
    """``ValueError`` naming every rule that (q, w, p) break, decided by the same Function as the C."""
    bits = invalid_bits(q, w, p, n_tubes, point_force_slots)
    if bits:
        raise ValueError(f"invalid input (invalid_input_bits = {int(bits)}): " + "; ".join(reasons(bits)))
