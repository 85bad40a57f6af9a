"""The one symbolic validator (``layout.validity``) against the Python checks on random raw inputs:
valid, on the tolerance boundaries, and broken one rule at a time."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.layout.validity import InvalidInput, check_encoded, invalid_bits, validity_function
from ctr_casadi.layout.vectors import LoadVector

SLOTS = 2


def random_design(rng, n):
    """A valid nested design (innermost first, inner tubes longer)."""
    p, od_prev = [], 0.0
    for i in range(n):
        inner = od_prev + rng.uniform(0.01e-3, 0.1e-3) if i else rng.choice([0.0, rng.uniform(0.1e-3, 0.4e-3)])
        outer = inner + rng.uniform(0.05e-3, 0.3e-3)
        od_prev = outer
        length = 0.35 * (1 - 0.1 * i) * rng.uniform(0.9, 1.0)
        curved = rng.choice([0.0, rng.uniform(0.01, 0.5 * length)])
        p += [inner, outer, length - curved, curved, rng.uniform(-8, 8), rng.uniform(40e9, 80e9),
              rng.uniform(20e9, 30e9), rng.choice([0.0, 6450.0])]
    return np.array(p)


def random_actuation(rng, p, n):
    """Valid when it can be, with equal betas and coincident tips (round-off only) as boundary cases."""
    lengths = np.array([p[8 * i + 2] + p[8 * i + 3] for i in range(n)])
    beta = np.zeros(n)
    beta[-1] = rng.uniform(0, 0.9 * lengths[-1]) if rng.random() > 0.1 else 0.0
    for i in range(n - 2, -1, -1):
        low, high = beta[i + 1], lengths[i] - (lengths[i + 1] - beta[i + 1])
        r = rng.random()
        beta[i] = low if r < 0.1 else high if r < 0.2 else rng.uniform(low, max(low, high))
    return np.concatenate([rng.uniform(-np.pi, np.pi, n), beta])


def random_loads(rng, n, exposed):
    layout = LoadVector(n, SLOTS)
    w = np.zeros(layout.size)
    w[layout.tip_forces] = rng.normal(0, 0.1, 3 * n)
    for j in range(SLOTS):
        if rng.random() < 0.6:
            w[layout.slot_position(j)] = rng.choice([0.0, exposed, rng.uniform(0, exposed)])
            w[layout.slot_force(j)] = rng.normal(0, 0.1, 3)
    return w


def mutate(rng, q, w, p, n):
    """Break (usually) one thing: a sign, an order, a location, a NaN or inf."""
    q, w, p = q.copy(), w.copy(), p.copy()
    kind = rng.integers(0, 8)
    if kind == 0:
        q[n + rng.integers(0, n)] = -rng.uniform(0, 0.01)
    elif kind == 1:
        q[n:] = q[n:][::-1] + rng.uniform(-1e-3, 1e-3)
    elif kind == 2:
        w[LoadVector(n, SLOTS).slot_position(rng.integers(0, SLOTS))] = rng.choice([-0.02, 1.0, np.nan])
    elif kind == 3:
        [q, w, p][rng.integers(0, 3)][0] = rng.choice([np.nan, np.inf, -np.inf])
    elif kind == 4:
        p[8 * rng.integers(0, n) + rng.integers(0, 8)] *= rng.choice([-1.0, 0.0])
    elif kind == 5:
        i = rng.integers(0, n)
        p[8 * i], p[8 * i + 1] = p[8 * i + 1], p[8 * i]
    elif kind == 6:
        q[n:] += rng.uniform(0.0, 0.5)
    return q, w, p


def python_rejects(q, w, p, n) -> bool:
    """Today's Python checks on raw vectors (every slot as a point force, as the layout cuts them)."""
    layout = LoadVector(n, SLOTS)
    try:
        robot = cc.Robot.from_design_vector(p)
        actuation = cc.Actuation.from_q(q)
        actuation.validate_for(robot)
        points = [(w[layout.slot_position(j)], tuple(w[layout.slot_force(j)])) for j in range(SLOTS)]
        loads = cc.Loads(tip_forces={i: tuple(w[layout.tip_force(i)]) for i in range(n)},
                         tip_moment=tuple(w[layout.tip_moment]), point_forces=points,
                         distributed_force=tuple(w[layout.distributed]), gravity=tuple(w[layout.gravity]))
        loads.validate_for(robot, actuation)
    except ValueError:
        return True
    return False


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_symbolic_rules_agree_with_python_checks(n):
    rng = np.random.default_rng(100 + n)
    seen = {True: 0, False: 0}
    for _ in range(250):
        p = random_design(rng, n)
        q = random_actuation(rng, p, n)
        w = random_loads(rng, n, float(p[2] + p[3] - q[n]))
        if rng.random() < 0.6:
            q, w, p = mutate(rng, q, w, p, n)
        with np.errstate(all="ignore"):
            bits = invalid_bits(q, w, p, n, SLOTS)
            rejected = python_rejects(q, w, p, n)
        assert bool(bits) == rejected, (q, w, p, bits)
        seen[rejected] += 1
    assert min(seen.values()) > 30  # both outcomes exercised


def test_each_rule_sets_its_bit(table2, demo_actuation):
    n, q, p = 3, demo_actuation.q, table2.design_vector()
    layout = LoadVector(n, SLOTS)
    w = np.zeros(layout.size)
    assert invalid_bits(q, w, p, n, SLOTS) == 0
    cases = {
        InvalidInput.BETA_ORDER: (np.r_[q[:n], 0.06, 0.07, 0.06], w, p),
        InvalidInput.BETA_NEGATIVE: (np.r_[q[:n], 0.12, 0.07, -0.01], w, p),
        InvalidInput.NONFINITE_Q: (np.r_[np.nan, q[1:]], w, p),
        InvalidInput.DIAMETER_ORDER: (q, w, np.r_[p[1], p[0], p[2:]]),
        InvalidInput.YOUNGS_MODULUS: (q, w, np.r_[p[:5], 0.0, p[6:]]),
    }
    at_minus = w.copy()
    at_minus[layout.slot_position(0)] = -0.02
    cases[InvalidInput.POINT_FORCE_LOCATION] = (q, at_minus, p)
    for bit, (qq, ww, pp) in cases.items():
        assert bit in invalid_bits(qq, ww, pp, n, SLOTS), bit
        with pytest.raises(ValueError, match=bit.name):
            check_encoded(qq, ww, pp, n, SLOTS)


def test_model_encode_raises_naming_the_field(table2, demo_actuation):
    model = cc.PCSModel(table2)
    with pytest.raises(ValueError, match="point_forces"):
        model.encode(demo_actuation, cc.Loads(point_forces=[(-0.02, (0.0, 0.1, 0.0))]))
    assert validity_function(3, model.point_force_slots).name_out() == ["invalid_input_bits"]
