"""The PCS model's coarse twin (``PCSModel(..., coarse_twin=True).continuation_model``): order 2 at 2
pieces per section, the same unknowns and layouts. That a cold solve's load followed on it and
polished on the model lands on the model's own root: tests/numerics/test_newton.py (Python) and
tests/codegen/test_codegen.py (the generated solve), beside the Cosserat twin."""

from __future__ import annotations

import ctr_casadi as cc
from ctr_casadi.models.pcs import CONTINUATION_ORDER, CONTINUATION_PIECES_PER_SECTION, PCSContinuationModel


def test_the_twin_is_the_same_model_on_a_coarser_grid(table2):
    # the generated solve calls the twin and the model with the same z, q, w and p vectors
    model = cc.PCSModel(table2, pieces_per_section=10, order=1, point_force_slots=1, coarse_twin=True)
    twin = model.continuation_model
    assert isinstance(twin, PCSContinuationModel) and twin is model.continuation_model  # built once
    assert (twin.order, twin.pieces_per_section, twin.formulation) == (CONTINUATION_ORDER, CONTINUATION_PIECES_PER_SECTION,
                                                                       "shooting")
    assert twin.name != model.name and twin.graph.name() != model.graph.name()
    assert (twin.n_unknowns, twin.load_size, twin.design_size, twin.point_force_slots) == (
        model.n_unknowns, model.load_size, model.design_size, model.point_force_slots)
    assert twin.robot is model.robot and twin.skip_empty_segments == model.skip_empty_segments
    assert twin.continuation_model is None and not twin.settings.coarse_continuation


def test_no_twin_where_the_unknowns_differ_or_it_saves_too_little(table2):
    # the paper formulation's unknowns are the corner positions: they depend on the pieces
    paper = cc.PCSModel(table2, pieces_per_section=10, order=1, formulation="paper")
    assert paper.n_unknowns != cc.PCSModel(table2, pieces_per_section=1, order=4, formulation="paper").n_unknowns
    assert paper.continuation_model is None
    for order, pieces in ((4, 1), (1, 5), (2, 3)):  # about the twin's cost or cheaper
        assert cc.PCSModel(table2, pieces_per_section=pieces, order=order, coarse_twin=True).continuation_model is None
    # every order and piece count of the shooting formulation has the same unknowns
    assert {cc.PCSModel(table2, pieces_per_section=n, order=o).n_unknowns for o in (1, 2, 4) for n in (1, 3)} == {6}
    # opt-in: without coarse_twin=True no PCS model has a twin (tests/studies/test_cold_starts.py, case 71)
    assert cc.PCSModel(table2, pieces_per_section=10, order=1).continuation_model is None
