"""Through the compiled C: invalid raw inputs come back INVALID_INPUT with
their bit (nothing solved), the symmetric fork comes back UNSTABLE, and the controller header
documents the codes."""

import math

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen.header import status_defines
from ctr_casadi.layout.validity import InvalidInput

SLOT_S = 3 * 3 + 3  # first point-force slot's s in w of a 3-tube model (LoadVector)


@pytest.fixture(scope="module")
def generated(table2, tmp_path_factory):
    model = cc.CosseratModel(table2, steps_per_segment=4)
    return cc.codegen.generate(model, tmp_path_factory.getbasetemp() / "ctr_casadi_build")


def raw(generated, role, q, w, **more):
    out = generated.evaluate(role, q=q, w=w, p=generated.design_vector, **more)
    return {name: np.array(value) for name, value in zip(out.function.name_out, out.outputs)}


def test_invalid_raw_inputs_are_reported_not_solved(generated, demo_actuation, table3_loads):
    model = generated.model
    w = model.load_layout.encode(table3_loads)
    assert model.load_layout.slot_position(0) == SLOT_S
    z0 = np.zeros(model.n_unknowns)
    behind = w.copy()
    behind[SLOT_S], behind[SLOT_S + 2] = -0.02, 0.1
    cases = {
        InvalidInput.BETA_ORDER: (np.r_[demo_actuation.alpha, 0.06, 0.07, 0.06], w),
        InvalidInput.BETA_NEGATIVE: (np.r_[demo_actuation.alpha, 0.12, 0.07, -0.01], w),
        InvalidInput.POINT_FORCE_LOCATION: (demo_actuation.q, behind),
        InvalidInput.NONFINITE_Q: (np.r_[np.nan, demo_actuation.q[1:]], w),
    }
    for bit, (q, w_case) in cases.items():
        for role, more in (("solve_tip", {"z0": z0, "cold_start": 1.0}), ("solve", {"z0": z0, "cold_start": 1.0}),
                           ("warm_step", {"z0": z0, "J0": np.zeros(model.n_unknowns ** 2)})):
            out = raw(generated, role, q, w_case, **more)
            assert int(out["status"][0]) == cc.SolveStatus.INVALID_INPUT, (bit, role)
            assert bit in InvalidInput(int(out["invalid_input_bits"][0])), (bit, role)
            assert out["converged"][0] == 0 and np.isnan(out["tip_position"]).all()
    valid = raw(generated, "solve_tip", demo_actuation.q, w, z0=z0, cold_start=1.0)
    assert int(valid["status"][0]) == cc.SolveStatus.CONVERGED and valid["invalid_input_bits"][0] == 0


def test_generated_status_matches_python(generated, demo_actuation, table3_loads):
    python = generated.model.solve(demo_actuation, table3_loads)
    c = generated.solve(demo_actuation, table3_loads)
    assert c.status is python.status is cc.SolveStatus.CONVERGED and c.stable
    tip = generated.solve_tip(demo_actuation.q, generated.model.load_layout.encode(table3_loads))
    assert tip.status is cc.SolveStatus.CONVERGED and tip.invalid_input_bits == 0


@pytest.mark.parametrize("fy", [0.0, 0.02, 0.2])
def test_generated_symmetric_fork_is_unstable(fy, tmp_path_factory):
    inner = cc.Tube(0.4e-3, 0.8e-3, 0.2, 0.1, 6.0, 70e9, 26e9)
    outer = cc.Tube(0.9e-3, 1.01e-3, 0.2, 0.1, 6.0, 70e9, 26e9)
    model = cc.CosseratModel(cc.Robot((inner, outer)), steps_per_segment=10)
    generated = cc.codegen.generate(model, tmp_path_factory.getbasetemp() / "ctr_casadi_build", with_jacobians=False,
                                    with_warm_step=False)
    actuation, loads = cc.Actuation((math.pi / 2, -math.pi / 2), (0.2, 0.2)), cc.Loads(tip_forces={0: (0.0, fy, 0.0)})
    solution = generated.solve(actuation, loads)
    assert solution.status is cc.SolveStatus.UNSTABLE and not solution.converged
    assert model.solve(actuation, loads).status is cc.SolveStatus.UNSTABLE


def test_header_documents_status_and_validity_codes(generated):
    text = generated.controller_header.read_text()
    prefix = generated.name.upper()
    for status in cc.SolveStatus:
        assert f"#define {prefix}_STATUS_{status.name} {int(status)}" in text
    for bit in InvalidInput:
        assert f"#define {prefix}_INVALID_{bit.name} {int(bit)}" in text


def test_compiled_warm_solve_defers_its_margin(table2, demo_actuation, table3_loads):
    """model.solve on the compiled backend: a warm step's stability_margin is the exact one,
    computed when read (and kept through pickling)."""
    import pickle

    from ctr_casadi.codegen.backend import using

    model = cc.PCSModel(table2, point_force_slots=0)
    with using("c"):
        cold = model.solve(demo_actuation, table3_loads)
        warm = model.solve(demo_actuation, table3_loads, guess=cold.unknowns)
        assert warm.strategy.startswith("warm-step") and "_margin" in warm.__dict__  # deferred
        assert warm.status is cc.SolveStatus.CONVERGED and warm.stable is True
        margin = warm.stability_margin
        assert pickle.loads(pickle.dumps(warm)).stability_margin == margin
    # Independently: numpy's SVD and det of the shooting Jacobian evaluated in CasADi's VM at each root.
    for solution in (cold, warm):
        jacobian = np.asarray(model.shooting_jacobian_function(solution.unknowns, *model.encode(demo_actuation, table3_loads)))
        assert solution.stability_margin == pytest.approx(np.linalg.svd(jacobian, compute_uv=False).min(), rel=1e-9)
        assert np.sign(np.linalg.det(jacobian)) == model.reference_det_sign and solution.stable is True


def test_status_defines_list_every_code():
    text = "\n".join(status_defines("ctr"))
    for status in cc.SolveStatus:
        assert f"#define CTR_STATUS_{status.name} {int(status)}" in text
