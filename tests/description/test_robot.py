"""Robot description and load validation: every invalid input is a ValueError naming the field.
(The presets are tested in test_presets.py, the load vector's layout in layout/test_vectors.py.)"""

import copy
import dataclasses
import json
import pickle

import pytest

import ctr_casadi as cc
from ctr_casadi.description.robot import ImplausibleValueWarning

MM = 1e-3


def tube(**overrides):
    values = dict(
        inner_diameter=0.4 * MM, outer_diameter=0.5 * MM, straight_length=0.1, curved_length=0.05,
        precurvature=5.0, youngs_modulus=70e9, shear_modulus=26e9,
    )
    values.update(overrides)
    return cc.Tube(**values)


def test_design_vector_round_trip(table2):
    assert cc.Robot.from_design_vector(table2.design_vector()) == table2


@pytest.mark.parametrize(
    "overrides, field",
    [
        (dict(outer_diameter=0.0), "outer_diameter"),
        (dict(outer_diameter=-1e-3), "outer_diameter"),
        (dict(inner_diameter=-1e-4), "inner_diameter"),
        (dict(inner_diameter=0.5 * MM), "inner_diameter"),
        (dict(inner_diameter=0.6 * MM), "inner_diameter"),
        (dict(straight_length=-0.01), "straight_length"),
        (dict(curved_length=-0.01), "curved_length"),
        (dict(straight_length=0.0, curved_length=0.0), "zero length"),
        (dict(youngs_modulus=0.0), "youngs_modulus"),
        (dict(shear_modulus=-1.0), "shear_modulus"),
        (dict(density=-1.0), "density"),
        (dict(precurvature=float("nan")), "precurvature"),
        (dict(youngs_modulus=float("inf")), "youngs_modulus"),
        (dict(straight_length=float("nan")), "straight_length"),
        (dict(precurvature="abc"), "precurvature"),
    ],
)
def test_invalid_tube(overrides, field):
    with pytest.raises(ValueError, match=field):
        tube(**overrides)


def test_tubes_must_nest():
    with pytest.raises(ValueError, match="nest"):
        cc.Robot((tube(), tube()))
    with pytest.raises(ValueError, match="at least one"):
        cc.Robot(())


def test_actuation_rules(table2, demo_actuation):
    demo_actuation.validate_for(table2)
    cases = [
        (cc.Actuation((0, 0), (0.1, 0.05)), "alpha must have length 3"),
        (cc.Actuation((0, 0, 0), (0.12, 0.13, 0.06)), "beta must be non-increasing"),
        (cc.Actuation((0, 0, 0), (0.12, 0.07, -0.01)), "beta must be >= 0"),
        (cc.Actuation((0, 0, 0), (0.2, 0.07, 0.06)), "tube tips must be non-increasing"),
        (cc.Actuation((0, 0, 0), (0.2, 0.16, 0.14)), "outermost tube's tip"),
    ]
    for actuation, message in cases:
        with pytest.raises(ValueError, match=message):
            actuation.validate_for(table2)
    with pytest.raises(ValueError, match="beta must have length 3"):
        cc.Actuation((0, 0, 0), (0.1, 0.05))
    with pytest.raises(ValueError, match="alpha"):
        cc.Actuation((0, float("nan"), 0), (0.12, 0.07, 0.06))
    with pytest.raises(ValueError, match="beta"):
        cc.Actuation((0, 0, 0), (0.12, float("inf"), 0.06))


def test_load_rules(table2, demo_actuation):
    with pytest.raises(ValueError, match="tip_forces names tube 3"):
        cc.Loads(tip_forces={3: (0, 0, 1)}).validate_for(table2, demo_actuation)
    with pytest.raises(ValueError, match="point_forces.*outside the exposed robot"):
        cc.Loads(point_forces=[(0.2, (0, 0, 1))]).validate_for(table2, demo_actuation)
    with pytest.raises(ValueError, match="point_forces.*outside the exposed robot"):
        cc.Loads(point_forces=[(-0.01, (0, 0, 1))]).validate_for(table2, demo_actuation)
    with pytest.raises(ValueError, match="tip_moment"):
        cc.Loads(tip_moment=(0, float("nan"), 0))
    with pytest.raises(ValueError, match="distributed_force must have length 3"):
        cc.Loads(distributed_force=(1, 2))
    with pytest.raises(ValueError, match="gravity"):
        cc.Loads(gravity=(0, 0, float("inf")))
    with pytest.raises(ValueError, match="tip_forces keys"):
        cc.Loads(tip_forces={"a": (0, 0, 1)})


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: cc.Loads(tip_forces=[1, 2, 3]), "tip_forces must be a mapping"),
        (lambda: cc.Loads(point_forces=5), "point_forces must be a sequence"),
        (lambda: cc.Robot(5), "tubes must be a sequence of Tube"),
        (lambda: cc.Robot(None), "tubes must be a sequence of Tube"),
        (lambda: cc.Actuation("abc", (0.1,)), "alpha must be a sequence of numbers"),
        (lambda: cc.Actuation((0, 0, 0), (-5e-13, -4e-13, 0)).validate_for(cc.presets.table2()),
         r"beta must be >= 0, got beta\[0\]"),
        (lambda: cc.CosseratModel(cc.presets.table2(), point_force_slots=None), "point_force_slots must be an integer"),
        (lambda: cc.CosseratModel(cc.presets.table2(), settings="fast"), "settings must be a ctr_casadi.SolverSettings"),
    ],
)
def test_wrong_types_are_value_errors(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_messages_blame_the_right_field_and_speak_in_mm(table2):
    with pytest.raises(ValueError, match=r"got 2 alpha and 3 beta values \(alpha must have length 3\)"):
        cc.Actuation((0, 0), (0.12, 0.07, 0.06))
    with pytest.raises(ValueError, match=r"tube 0's tip must lie beyond the base plate: it is 35 mm behind it"):
        cc.Actuation((0, 0, 0), (0.30, 0.07, 0.06)).validate_for(table2)
    with pytest.raises(ValueError, match=r"got 120 mm < 130 mm"):
        cc.Actuation((0, 0, 0), (0.12, 0.13, 0.06)).validate_for(table2)
    with pytest.raises(ValueError, match=r"ID = 0.5 mm >= OD = 0.4 mm"):
        cc.Tube(0.5e-3, 0.4e-3, 0.1, 0.05, 5.0, 70e9, 26e9)


@pytest.mark.parametrize(
    "values, field, unit",
    [
        ((0.5e-3, 0.9, 0.1, 0.05, 5.0, 70e9, 26e9), "outer_diameter", "diameters are in metres"),
        ((0.5e-3, 0.9e-3, 3.0, 0.05, 5.0, 70e9, 26e9), "straight_length", "lengths are in metres"),
        ((0.5e-3, 0.9e-3, 0.1, 0.05, 5.0, 70.0, 26e9), "youngs_modulus", "moduli are in Pa"),
    ],
)
def test_implausible_magnitudes_warn_once_with_the_unit_expected(values, field, unit):
    with pytest.warns(ImplausibleValueWarning) as caught:
        cc.Tube(*values)
    assert len(caught) == 1
    message = str(caught[0].message)
    assert message.startswith(field) and unit in message and "\n" not in message


def test_the_paper_robots_raise_no_warning():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cc.presets.table2()
        cc.presets.table5()


def test_tip_forces_are_read_only_and_still_a_dict():
    # A Loads is validated once and its load vector cached per object by the compiled warm
    # solve: a force changed in place would skip both. It still compares, pickles and copies.
    loads = cc.Loads(tip_forces={0: (0, -0.05, 0)})
    for mutate in (lambda f: f.__setitem__(0, (0, -0.2, 0)), lambda f: f.update({1: (0, 0, 1)}),
                   lambda f: f.pop(0), lambda f: f.clear(), lambda f: f.__delitem__(0),
                   lambda f: f.setdefault(2, (1, 1, 1))):
        with pytest.raises(TypeError, match="read-only"):
            mutate(loads.tip_forces)
    assert loads.tip_forces == {0: (0.0, -0.05, 0.0)} and isinstance(loads.tip_forces, dict)
    assert pickle.loads(pickle.dumps(loads)) == loads and copy.deepcopy(loads) == loads
    assert json.loads(json.dumps(loads.tip_forces)) == {"0": [0.0, -0.05, 0.0]}
    moved = dataclasses.replace(loads, tip_forces={1: (0, 0, 1)})
    assert moved.tip_forces == {1: (0.0, 0.0, 1.0)} and loads.tip_forces == {0: (0.0, -0.05, 0.0)}
