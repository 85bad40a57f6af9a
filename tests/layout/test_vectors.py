"""The named layouts of p, w and the state matrix (``ctr_casadi.layout.vectors``). These tests
check the literal positions on purpose: they are the layouts' definition (module docstring), and
every other test reads entries through the names."""

import casadi as ca
import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.description.robot import TUBE_PARAMETERS
from ctr_casadi.layout.vectors import DesignVector, LoadVector, StateMatrix

from ..conftest import ROUND_OFF


# --- load vector ---------------------------------------------------------------------------
def test_load_vector_layout():
    loads = cc.Loads(
        tip_forces={1: (1, 2, 3)}, tip_moment=(4, 5, 6), point_forces=[(0.05, (7, 8, 9))],
        distributed_force=(10, 11, 12), gravity=(13, 14, 15),
    )
    w = LoadVector(3, 2).encode(loads)
    assert w.shape == (3 * 3 + 3 + 8 + 6,)
    np.testing.assert_array_equal(w[3:6], [1, 2, 3])
    np.testing.assert_array_equal(w[9:12], [4, 5, 6])
    np.testing.assert_array_equal(w[12:16], [0.05, 7, 8, 9])
    np.testing.assert_array_equal(w[16:20], 0)
    np.testing.assert_array_equal(w[20:], [10, 11, 12, 13, 14, 15])
    with pytest.raises(ValueError, match="point_force_slots"):
        LoadVector(3, 0).encode(loads)


def test_load_vector_slices_of_three_tubes_and_two_slots():
    layout = LoadVector(3, 2)
    assert layout.size == 26
    assert [layout.tip_force(i) for i in range(3)] == [slice(0, 3), slice(3, 6), slice(6, 9)]
    assert layout.tip_forces == slice(0, 9)
    assert layout.tip_moment == slice(9, 12)
    assert layout.slots == slice(12, 20)
    assert [layout.slot_position(k) for k in range(2)] == [12, 16]
    assert [layout.slot_force(k) for k in range(2)] == [slice(13, 16), slice(17, 20)]
    assert layout.distributed == slice(20, 23)
    assert layout.gravity == slice(23, 26)


@pytest.mark.parametrize("n_tubes, slots", [(1, 0), (2, 1), (3, 2), (4, 5)])
def test_load_vector_parts_tile_the_vector(n_tubes, slots):
    layout = LoadVector(n_tubes, slots)
    owner = np.zeros(layout.size, dtype=int)
    parts = [layout.tip_forces, layout.tip_moment, layout.distributed, layout.gravity]
    parts += [slice(layout.slot_position(k), layout.slot_position(k) + 1) for k in range(slots)]
    parts += [layout.slot_force(k) for k in range(slots)]
    for part in parts:
        owner[part] += 1
    np.testing.assert_array_equal(owner, 1)  # every entry in exactly one part
    assert [layout.tip_force(i).start for i in range(n_tubes)] == list(range(0, 3 * n_tubes, 3))


@pytest.mark.parametrize("slots", (0, 2))
def test_split_returns_the_parts_at_the_named_slices(slots):
    layout = LoadVector(3, slots)
    w = ca.SX.sym("w", layout.size)
    parts = layout.split(w)
    f = ca.Function("split", [w], list(parts))
    value = np.arange(1.0, layout.size + 1)
    tip_forces, tip_moment, point_s, point_forces, distributed, gravity = (np.asarray(v) for v in f(value))
    for i in range(3):
        np.testing.assert_array_equal(tip_forces[:, i], value[layout.tip_force(i)])
    np.testing.assert_array_equal(tip_moment.ravel(), value[layout.tip_moment])
    np.testing.assert_array_equal(distributed.ravel(), value[layout.distributed])
    np.testing.assert_array_equal(gravity.ravel(), value[layout.gravity])
    assert point_s.shape == (slots, 1) and point_forces.shape == (3, slots)
    for k in range(slots):
        assert point_s[k, 0] == value[layout.slot_position(k)]
        np.testing.assert_array_equal(point_forces[:, k], value[layout.slot_force(k)])


def test_split_of_a_numeric_vector_equals_the_loads():
    loads = cc.Loads(tip_forces={0: (1, 2, 3), 2: (4, 5, 6)}, point_forces=[(0.02, (7, 8, 9)), (0.04, (1, 0, 0))],
                     gravity=cc.DEFAULT_GRAVITY)
    layout = LoadVector(3, 2)
    parts = layout.split(ca.DM(layout.encode(loads)))
    np.testing.assert_array_equal(np.asarray(parts.tip_forces), [[1, 0, 4], [2, 0, 5], [3, 0, 6]])
    np.testing.assert_array_equal(np.asarray(parts.point_s).ravel(), [0.02, 0.04])
    np.testing.assert_array_equal(np.asarray(parts.point_forces), [[7, 1], [8, 0], [9, 0]])
    np.testing.assert_array_equal(np.asarray(parts.gravity).ravel(), cc.DEFAULT_GRAVITY)
    np.testing.assert_array_equal(np.asarray(parts.distributed).ravel(), 0.0)


def test_force_mask_scales_the_loads_and_keeps_the_point_force_locations():
    loads = cc.Loads(tip_forces={0: (0.1, 0.2, 0.3)}, tip_moment=(0.01, 0, 0),
                     point_forces=[(0.05, (1, 2, 3)), (0.07, (0, 0, 1))], distributed_force=(0, 1, 0),
                     gravity=cc.DEFAULT_GRAVITY)
    layout = LoadVector(3, 2)
    mask = layout.force_mask()
    assert set(np.flatnonzero(mask == 0)) == {layout.slot_position(0), layout.slot_position(1)}
    assert set(np.unique(mask)) == {0.0, 1.0}
    w, lam = layout.encode(loads), 0.3
    np.testing.assert_allclose(w * (1 - mask + lam * mask), layout.encode(loads.scaled(lam)), rtol=ROUND_OFF, atol=0)


def test_wrench_selection_places_the_tip_wrench():
    layout = LoadVector(3, 1)
    selection = layout.wrench_selection()
    assert selection.shape == (layout.size, 6)
    force, moment = np.array([0.1, -0.2, 0.3]), np.array([0.004, 0.005, -0.006])
    expected = layout.encode(cc.Loads(tip_forces={0: tuple(force)}, tip_moment=tuple(moment)))
    np.testing.assert_array_equal(selection @ np.concatenate([force, moment]), expected)
    # each column is one unit entry of w
    np.testing.assert_array_equal(selection.sum(axis=0), 1.0)


def test_encode_rejects_an_unknown_tube():
    with pytest.raises(ValueError, match="tip_forces names tube 3"):
        LoadVector(3, 0).encode(cc.Loads(tip_forces={3: (0, 0, 1)}))


# --- state matrix --------------------------------------------------------------------------
def test_state_matrix_rows():
    layout = StateMatrix(3)
    assert (layout.arc_length, layout.position, layout.frame, layout.moment) == (
        slice(0, 1), slice(1, 4), slice(4, 13), slice(13, 16))
    assert (layout.twist_angle, layout.torsion, layout.size) == (slice(16, 19), slice(19, 22), 22)


@pytest.mark.parametrize("n_tubes", (1, 2, 3, 5))
def test_state_rows_tile_the_column_in_the_named_order(n_tubes):
    layout = StateMatrix(n_tubes)
    rows = [getattr(layout, name) for name in layout.ROWS]
    assert rows[0].start == 0 and rows[-1].stop == layout.size == 16 + 2 * n_tubes
    assert all(a.stop == b.start for a, b in zip(rows[:-1], rows[1:]))


def test_column_and_unpack_round_trip():
    layout = StateMatrix(2)
    frame = np.arange(1.0, 10.0).reshape(3, 3)  # not symmetric: the order of the entries shows
    column = np.asarray(layout.column(0.05, [1, 2, 3], frame, [4, 5, 6], [7, 8], [9, 10])).ravel()
    assert column.size == layout.size
    np.testing.assert_array_equal(np.asarray(layout.rotation(ca.DM(column))), frame)
    np.testing.assert_array_equal(column[layout.frame], frame.ravel(order="F"))  # column-major
    states = np.column_stack([column, 2 * column])
    rows = layout.unpack(states)
    assert list(rows) == list(layout.ROWS)
    np.testing.assert_array_equal(rows["arc_length"], [[0.05, 0.1]])
    np.testing.assert_array_equal(rows["position"][:, 1], [2, 4, 6])
    np.testing.assert_array_equal(rows["moment"][:, 0], [4, 5, 6])
    np.testing.assert_array_equal(rows["twist_angle"][:, 0], [7, 8])
    np.testing.assert_array_equal(rows["torsion"][:, 1], [18, 20])


# --- design vector -------------------------------------------------------------------------
def test_design_vector_positions_follow_the_robot(table2):
    layout = DesignVector(3)
    p = table2.design_vector()
    assert layout.width == len(TUBE_PARAMETERS) == 8 and layout.size == p.size == 24
    assert layout.index(0, "inner_diameter") == 0 and layout.index(2, "density") == 23
    for i, tube in enumerate(table2.tubes):
        for name in TUBE_PARAMETERS:
            assert p[layout.index(i, name)] == getattr(tube, name)


def test_design_split_and_derived_properties(table2):
    tubes = DesignVector(3).split(table2.design_vector())
    assert tubes.n_tubes == 3
    for i, tube in enumerate(table2.tubes):
        assert tubes.outer_diameter[i] == tube.outer_diameter
        assert tubes.precurvature[i] == tube.precurvature
        assert tubes.second_moment[i] == pytest.approx(tube.second_moment, rel=ROUND_OFF)
        assert tubes.bending_stiffness[i] == pytest.approx(tube.bending_stiffness, rel=ROUND_OFF)
        assert tubes.torsional_stiffness[i] == pytest.approx(tube.torsional_stiffness, rel=ROUND_OFF)
        assert tubes.mass_per_length[i] == pytest.approx(tube.area * tube.density, rel=ROUND_OFF)
        assert tubes.length[i] == pytest.approx(tube.length, rel=ROUND_OFF)


def test_design_split_is_symbolic(table5):
    layout = DesignVector(2)
    p = ca.SX.sym("p", layout.size)
    tubes = layout.split(p)
    f = ca.Function("stiffness", [p], [ca.vertcat(*tubes.bending_stiffness)])
    np.testing.assert_allclose(np.asarray(f(table5.design_vector())).ravel(),
                               [t.bending_stiffness for t in table5.tubes], rtol=ROUND_OFF)
