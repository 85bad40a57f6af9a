"""Actuation CSV files (the input of ``ctr-casadi path --actuations``): the round trip, and one
error naming the file, the line an editor shows and the column or rule for every bad file."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.apps.actuation_files import actuation_header, read_actuations_csv, write_actuations_csv
from ctr_casadi.description.robot import ImplausibleValueWarning

HEADER = "alpha_1,alpha_2,beta_1,beta_2\n"
GOOD = "0,0,0.195,0.115\n"


def test_header_is_one_based_alpha_then_beta():
    assert actuation_header(3) == ["alpha_1", "alpha_2", "alpha_3", "beta_1", "beta_2", "beta_3"]


def test_round_trip_is_exact(tmp_path, table5):
    path = cc.presets.table6_path(3, stride=20)
    target = tmp_path / "p.csv"
    write_actuations_csv(target, path)
    np.testing.assert_array_equal(read_actuations_csv(target, table5), np.array([a.q for a in path]))


def test_blank_lines_and_a_byte_order_mark_are_accepted(tmp_path, table5):
    target = tmp_path / "p.csv"
    target.write_text("\ufeff" + HEADER + "\n" + GOOD + " , , , \n0.5,0.25,0.19,0.11\n\n", encoding="utf-8")
    np.testing.assert_array_equal(read_actuations_csv(target, table5), [[0, 0, 0.195, 0.115], [0.5, 0.25, 0.19, 0.11]])


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty file, expected the header alpha_1,alpha_2,beta_1,beta_2"),
        (HEADER, "no steps after the header"),
        ("alpha_1,alpha_2,alpha_3,beta_1,beta_2,beta_3\n0,0,0,0.12,0.07,0.06\n",
         "line 1: expected the header alpha_1,alpha_2,beta_1,beta_2 (the robot has 2 tubes), got "
         "alpha_1,alpha_2,alpha_3,beta_1,beta_2,beta_3 (a file for 3 tubes)"),
        ("alpha_0,alpha_1,beta_0,beta_1\n" + GOOD, "line 1: expected the header alpha_1,alpha_2,beta_1,beta_2"),
        ("step,path_s,alpha_0,alpha_1,beta_0,beta_1,tip_x\n0,0,0,0,0.195,0.115,0\n", "this is a path result"),
        (HEADER + GOOD + "0,0,0.195\n", "line 3: too few columns: expected 4 (alpha_1 .. beta_2), got 3"),
        (HEADER + GOOD + "0,0,0.195,0.115,7\n", "line 3: too many columns: expected 4, got 5"),
        (HEADER + GOOD + "\n0,x,0.195,0.115\n", "line 4: column alpha_2: expected a number, got 'x'"),
        (HEADER + GOOD + "0,0,nan,0.115\n", "line 3: column beta_1: expected a finite number, got 'nan'"),
        (HEADER + GOOD * 5 + "0,0,0.1,0.115\n", "line 7: beta must be non-increasing from the innermost tube out"),
        (HEADER + "0,0,195,115\n", "line 2: tube 0's tip must lie beyond the base plate"),
    ],
)
def test_a_bad_file_is_one_error_naming_file_line_and_rule(tmp_path, table5, text, message):
    target = tmp_path / "mypath.csv"
    target.write_text(text)
    with pytest.raises(ValueError) as caught:
        read_actuations_csv(target, table5)
    error = str(caught.value)
    assert error.startswith(f"{target}: ") and message in error and "\n" not in error


def test_a_beta_error_in_mm_says_beta_is_in_metres(tmp_path, table5):
    target = tmp_path / "mm.csv"
    target.write_text(HEADER + "0,0,195,115\n")
    with pytest.raises(ValueError, match="beta is in m: 195 looks like mm"):
        read_actuations_csv(target, table5)


def test_a_missing_file_is_named(tmp_path, table5):
    with pytest.raises(ValueError, match="missing.csv: no such actuation file"):
        read_actuations_csv(tmp_path / "missing.csv", table5)


def test_degrees_warn_once_per_file_naming_the_first_line(tmp_path, table5):
    target = tmp_path / "deg.csv"
    target.write_text(HEADER + GOOD + "90,0,0.195,0.115\n180,45,0.195,0.115\n")
    with pytest.warns(ImplausibleValueWarning) as caught:
        Q = read_actuations_csv(target, table5)
    assert len(caught) == 1
    text = str(caught[0].message)
    assert "line 3: alpha is in rad" in text and "looks like degrees" in text and "(and 1 more rows)" in text
    assert Q[2, 0] == 180.0  # valid, so read as given (not converted)
