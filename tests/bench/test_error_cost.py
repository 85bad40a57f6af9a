"""The error-cost benchmark's bookkeeping (``ctr_casadi.bench.error_cost``): which models it runs,
the equal-cost interpolation and the slot ratios, on made-up timings (nothing is compiled)."""

import pytest

from ctr_casadi.bench.error_cost import equal_cost_rows, model_cases, slot_rows


def _entry(model, family, group, cost, error=1.0, residual=None):
    return {"model": model, "family": family, "group": group, "warm step [us]": cost, "max tip error [um]": error,
            "one residual [us]": cost / 10, "residual alone [us]": residual or cost / 12}


def test_every_slot_row_has_its_zero_slot_model_on_the_curve():
    for quick in (False, True):
        cases = model_cases(quick)
        labels = {label for label, _, group, _ in cases if group == "curve"}
        slot_bases = {label.split(", 2 slots")[0] for label, _, group, _ in cases if group == "slots"}
        assert slot_bases and slot_bases <= labels
        assert {family for _, family, _, _ in cases} == {"PCS", "Cosserat"}


def test_equal_cost_is_a_log_log_interpolation_between_the_rk4_points():
    entries = [_entry("RK4 a", "Cosserat", "curve", 100.0, 100.0), _entry("RK4 b", "Cosserat", "curve", 400.0, 1.0),
               _entry("PCS x", "PCS", "curve", 200.0, 0.1), _entry("PCS y", "PCS", "curve", 50.0, 10.0)]
    rows = {r["model"]: r for r in equal_cost_rows(entries)}
    # cost 200 is halfway (in log) between 100 and 400: the RK4 error there is 10
    assert rows["PCS x"]["RK4 error at this cost [um]"] == pytest.approx(10.0)
    assert rows["PCS x"]["RK4 cost for this error [us]"] is None  # 0.1 um is below every RK4 point
    assert rows["PCS y"]["RK4 error at this cost [um]"] is None
    assert rows["PCS y"]["RK4 cost for this error [us]"] == pytest.approx(200.0)


def test_slot_ratios_are_against_the_zero_slot_model():
    entries = [_entry("M", "PCS", "curve", 100.0), _entry("M, 2 slots", "PCS", "slots", 105.0),
               _entry("M, 2 slots, empty segments evaluated", "PCS", "slots", 130.0)]
    (row,) = slot_rows(entries)
    assert row["model"] == "M"
    assert row["warm step [us] ratio 2/0 after"] == pytest.approx(1.05)
    assert row["warm step [us] ratio 2/0 before"] == pytest.approx(1.3)
