"""Generated C: same results as the Python solve, honest convergence flag, build cache, the C
controller example."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen import CodegenSettings, build_hash, solve_functions
from ctr_casadi.numerics.convergence import is_converged, residual_norm
from ctr_casadi.numerics.status import status_from_values
from ctr_casadi.policy.broyden import quasi_newton
from ctr_casadi.policy.det_sign import dense_inverse

from ..conftest import COLD_HEAVY_ACTUATIONS
from ..references import reference_load_continuation

REPO = Path(__file__).resolve().parents[2]
STEPS = 4  # small model: the generated C does not grow with the steps (mapaccum), solves are fast


def mild_actuation():
    return cc.Actuation(alpha=(0.0, 0.4, 0.8), beta=(0.12, 0.07, 0.06))


@pytest.fixture(scope="module")
def model():
    return cc.CosseratModel(cc.presets.table2(), steps_per_segment=STEPS)


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    # The session's base temp folder: test modules that build the same library share it.
    return tmp_path_factory.getbasetemp() / "ctr_casadi_build"


@pytest.fixture(scope="module")
def generated(model, build_dir):
    return cc.codegen.generate(model, out_dir=build_dir)


def assert_same_solution(a, b, atol=1e-12):
    assert a.converged and b.converged
    np.testing.assert_allclose(a.unknowns, b.unknowns, rtol=0, atol=atol * max(1.0, np.abs(b.unknowns).max()))
    np.testing.assert_allclose(a.tip_position, b.tip_position, rtol=0, atol=atol)
    np.testing.assert_allclose(a.tip_rotation, b.tip_rotation, rtol=0, atol=atol)
    np.testing.assert_allclose(a.backbone, b.backbone, rtol=0, atol=atol)
    np.testing.assert_allclose(a.arc_length, b.arc_length, rtol=0, atol=atol)
    np.testing.assert_allclose(a.frames, b.frames, rtol=0, atol=atol)
    np.testing.assert_allclose(a.twist_angle, b.twist_angle, rtol=0, atol=atol)


ACTUATIONS = [
    mild_actuation(),
    cc.Actuation(alpha=(0.3, 1.0, 1.6), beta=(0.105, 0.075, 0.065)),
    cc.Actuation(alpha=(0.0, 0.2, 0.4), beta=(0.1, 0.07, 0.06)),
]


@pytest.mark.parametrize("actuation", ACTUATIONS)
def test_generated_solve_equals_python_solve(model, generated, actuation):
    # Cold, unloaded: plain Newton from the zero guess in both (Python needs no continuation).
    python = model.solve(actuation)
    assert python.strategy == "fast-newton"
    cold = generated.solve(actuation)
    assert cold.residual_norm <= generated.settings.tolerance
    assert_same_solution(cold, python)
    assert cold.model == python.model and cold.iterations == python.iterations == 1  # rootfinder calls
    # Loaded, warm-started near the Python solution (how a controller calls it).
    loads = cc.presets.table3_loads()
    python = model.solve(actuation, loads)
    guess = python.unknowns * (1 + 1e-3) + 1e-3
    assert_same_solution(generated.solve(actuation, loads, guess=guess), model.solve(actuation, loads, guess=guess))


def test_converged_flag_reports_failure(model):
    # One Newton iteration from the zero guess cannot reach the tolerance: the flag must say so.
    solve = solve_functions(model, CodegenSettings(max_iter=1, continuation=False))["solve_tip"]
    q, w, p = model.encode(mild_actuation(), cc.presets.table3_loads())
    z, _, _, norm, converged, *_ = solve(q, w, p, np.zeros(model.n_unknowns), 1)
    assert float(converged) == 0.0
    assert float(norm) > 1e-9
    # Plain Newton from zero does not reach the loaded shape in 30 iterations either (Python
    # needs load continuation there) ...
    plain = solve_functions(model, CodegenSettings(continuation=False))["solve_tip"]
    assert float(plain(q, w, p, np.zeros(model.n_unknowns), 1)[4]) == 0.0
    # ... the fallback's load continuation does, and the reported norm is the graph's residual.
    solve = solve_functions(model, CodegenSettings())["solve_tip"]
    z, _, _, norm, converged, *_ = solve(q, w, p, np.zeros(model.n_unknowns), 1)
    assert float(converged) == 1.0
    residual = np.asarray(model.residual_function(z, q, w, p)).ravel()
    assert float(norm) == pytest.approx(np.max(np.abs(residual)), rel=0, abs=1e-15)


def test_cold_loaded_solve_reaches_the_python_root(model, generated):
    # Both continue in the load, by different steps: the same root, not the same last iterate,
    # so agreement is to the solver tolerance, not to rounding.
    loads = cc.presets.table3_loads()
    strategies = []
    for actuation in ACTUATIONS + [cc.presets.demo_actuation()]:
        python = model.solve(actuation, loads)
        cold = generated.solve(actuation, loads)
        strategies.append(cold.strategy)
        assert_same_solution(cold, python, atol=1e-9)
    assert "fast-newton+load-continuation" in strategies


def test_nan_input_is_not_converged(model):
    solve = solve_functions(model, CodegenSettings())["solve_tip"]
    q, w, p = model.encode(mild_actuation(), cc.presets.table3_loads())
    w = w.copy()
    w[0] = np.nan  # bypasses validation on purpose: the flag must still be honest
    assert float(solve(q, w, p, np.zeros(model.n_unknowns), 1)[4]) == 0.0


def test_cache_reuses_build(model, build_dir, generated):
    again = cc.codegen.generate(model, out_dir=build_dir)
    assert not again.rebuilt
    assert again.library == generated.library
    assert again.library.stat().st_mtime_ns == generated.library.stat().st_mtime_ns
    assert again.c_size_bytes == generated.c_size_bytes > 0
    assert generated.controller_header.exists() and generated.header.exists()
    # The hash changes with the compiler flags and the Function.
    functions = cc.codegen.generated_functions(model, CodegenSettings())
    base = build_hash(functions, "gcc", ("-O3",), "")
    assert build_hash(functions, "gcc", ("-O2",), "") != base
    other = cc.codegen.generated_functions(model, CodegenSettings(tolerance=1e-10))
    assert build_hash(other, "gcc", ("-O3",), "") != base


def test_cflags_environment_override(monkeypatch):
    monkeypatch.setenv("CTR_CASADI_CFLAGS", "-O2 -fPIC -shared -march=native")
    assert CodegenSettings().resolved_cflags() == ("-O2", "-fPIC", "-shared", "-march=native")
    monkeypatch.delenv("CTR_CASADI_CFLAGS")
    assert CodegenSettings().resolved_cflags() == ("-O3", "-fPIC", "-shared")


def test_specialized_library_matches(model, build_dir):
    specialized = cc.codegen.generate(model, out_dir=build_dir, specialize=True)
    assert specialized.function("solve_tip").n_in() == 4  # q, w, z0, cold_start: p is embedded
    assert_same_solution(specialized.solve(mild_actuation()), model.solve(mild_actuation()))
    loads = cc.presets.table3_loads()
    guess = model.solve(mild_actuation(), loads).unknowns + 1e-3
    assert_same_solution(
        specialized.solve(mild_actuation(), loads, guess=guess), model.solve(mild_actuation(), loads, guess=guess)
    )
    other_robot = cc.Robot(cc.presets.table2().tubes)
    with pytest.raises(ValueError, match="robot"):
        specialized.solve(mild_actuation(), loads, robot=other_robot)


def test_bad_arguments(model, build_dir):
    with pytest.raises(ValueError, match="name"):
        cc.codegen.generate(model, out_dir=build_dir, name="not a C name")
    with pytest.raises(ValueError, match="model"):
        cc.codegen.generate("cosserat", out_dir=build_dir)
    with pytest.raises(ValueError, match="max_iter"):
        CodegenSettings(max_iter=0)
    with pytest.raises(ValueError, match="unknown codegen settings"):
        cc.codegen.generate(model, out_dir=build_dir, tolerence=1e-9)


@pytest.mark.parametrize("field, value", [
    ("tolerance", "x"), ("tolerance", 0.0), ("max_iter", None), ("max_iter", 2.5), ("specialize", "no"),
    ("cflags", "-O2 -fPIC"), ("cflags", ("-O2", 3)), ("compiler", ""), ("cold_start_load_number", float("nan")),
    ("max_continuation_solves", 0), ("derivative_directions", 0), ("warm_broyden", 1),
])
def test_settings_name_the_bad_field(field, value):
    with pytest.raises(ValueError, match=field):
        CodegenSettings(**{field: value})


def test_settings_normalize_their_fields():
    settings = CodegenSettings(cflags=["-O2", "-fPIC", "-shared"], max_iter=30.0, cold_start_load_number=float("inf"))
    assert settings.cflags == ("-O2", "-fPIC", "-shared") and settings.resolved_cflags() == settings.cflags
    assert settings == CodegenSettings(cflags=("-O2", "-fPIC", "-shared"), cold_start_load_number=float("inf"))
    assert hash(settings)  # the whole settings are the cache key of the generated Functions


@pytest.mark.slow
def test_c_controller_reaches_target(tmp_path):
    """The example as a user builds and runs it: ``build.py`` with its defaults (Cosserat, 40 RK4
    steps per segment), then ``resolved_rate`` from its default start (which the old 4-stage
    ramp of the example could not solve). ``build.py`` runs in a subprocess that must import this
    checkout, not whatever ctr_casadi is installed."""
    model = cc.CosseratModel(cc.presets.table2())  # the example's model: build.py's defaults
    loads = cc.presets.table3_loads()
    target = model.solve(cc.Actuation(alpha=(0.3, 1.0, 1.6), beta=(0.105, 0.075, 0.065)), loads)
    start = mild_actuation()  # resolved_rate.c's default start
    assert target.converged
    assert np.linalg.norm(target.tip_position - model.solve(start, loads).tip_position) > 0.02
    environment = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")]))}
    built = subprocess.run(
        [sys.executable, str(REPO / "examples" / "c" / "build.py"), "--out", str(tmp_path)],
        capture_output=True, text=True, check=True, env=environment,
    )
    executable = built.stdout.strip().splitlines()[-1]
    run = subprocess.run([executable, *(f"{v:.17g}" for v in target.tip_position)], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    steps = [line for line in run.stdout.splitlines() if line.startswith("step")]
    assert len(steps) > 3
    assert all("converged 1" in line for line in steps)
    final_error_mm = float(steps[-1].split("tip error")[1].split("mm")[0])
    assert final_error_mm <= 0.1
    # The controller's final actuation must be valid, and Python agrees with its final tip.
    final = run.stdout.split("final actuation alpha = (")[1]
    alpha = [float(v) for v in final.split(")")[0].split(",")]
    beta = [float(v) for v in final.split("beta = (")[1].split(")")[0].split(",")]
    check = model.solve(cc.Actuation(alpha, beta), loads)  # validates the actuation rules
    assert np.linalg.norm(check.tip_position - target.tip_position) <= 1e-4 + 1e-6


def test_chord_variant_agrees_to_the_tolerance(model):
    # The chord-Newton first attempt (one Jacobian per solve) lands on the same root as Newton.
    loads = cc.presets.table3_loads()
    python = model.solve(mild_actuation(), loads)
    nearby = cc.Actuation(alpha=(0.01, 0.41, 0.81), beta=(0.11995, 0.06995, 0.05995))
    reference = model.solve(nearby, loads, guess=python.unknowns)
    for chord in (1, 4):  # 1 step misses the tolerance and falls back to fast_newton
        solve = solve_functions(model, CodegenSettings(chord_iterations=chord))["solve_tip"]
        q, w, p = model.encode(nearby, loads)
        z, tip, _, norm, converged, *_ = solve(q, w, p, python.unknowns, 0)
        assert float(converged) == 1.0 and float(norm) <= 1e-9
        np.testing.assert_allclose(np.asarray(tip).ravel(), reference.tip_position, rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="chord_iterations"):
        CodegenSettings(chord_iterations=-1)


def scalar(value) -> float:
    return float(np.asarray(value).ravel()[0])


def nearby_path(count=4):
    return [cc.Actuation(alpha=(0.01 * k, 0.4 + 0.01 * k, 0.8 + 0.01 * k), beta=(0.12 - 5e-5 * k, 0.07 - 5e-5 * k, 0.06 - 5e-5 * k))
            for k in range(count)]


def test_warm_step_carries_the_jacobian(model, generated):
    # A controller path: the first call gets J0 = 0 (singular: chord impossible), later calls the
    # previous call's J. C equals the virtual machine to rounding; both reach the Python root.
    loads = cc.presets.table3_loads()
    path = nearby_path()
    vm = cc.codegen.warm_step_function(model, generated.settings)
    c = generated.function("warm_step")
    assert c.name_out() == list(cc.codegen.WARM_STEP_OUTPUTS)
    z = model.solve(path[0], loads).unknowns
    J = np.zeros((model.n_unknowns, model.n_unknowns))
    stages = []
    for actuation in path[1:]:
        q, w, p = model.encode(actuation, loads)
        out = [np.asarray(v) for v in c.call([q, w, p, z, J])]
        reference = [np.asarray(v) for v in vm.call([q, w, p, z, J])]
        for a, b in zip(out, reference):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        named = dict(zip(c.name_out(), out))
        assert scalar(named["converged"]) == 1.0 and scalar(named["residual_norm"]) <= generated.settings.tolerance
        residual = np.asarray(model.residual_function(named["z"], q, w, p)).ravel()
        assert scalar(named["residual_norm"]) == pytest.approx(np.abs(residual).max(), rel=0, abs=1e-15)
        python = model.solve(actuation, loads, guess=z)
        # Two different iterations to residuals <= tol: |z - z_python| <= |J^-1| (|r| + |r_python|).
        exact = np.asarray(model.shooting_jacobian_function(python.unknowns, q, w, p))
        bound = np.linalg.norm(np.linalg.inv(exact), np.inf) * (scalar(named["residual_norm"]) + python.residual_norm)
        assert np.abs(named["z"].ravel() - python.unknowns).max() <= bound * 1.01 + 1e-14
        np.testing.assert_allclose(named["tip_position"].ravel(), python.tip_position, rtol=0, atol=1e-9)
        stages.append(int(scalar(named["stage"])))
        z, J = named["z"].ravel(), named["jacobian"]
    assert stages[0] == 1  # J0 = 0 -> a fresh Jacobian
    assert stages[1:] == [0] * (len(stages) - 1)  # then the carried J suffices


def test_warm_step_falls_back_to_the_full_solve(model):
    # No chord steps: both chord stages only test the guess, so the full solve runs; it takes the
    # same iterates as the Python Newton solve and returns the exact Jacobian at its root.
    loads = cc.presets.table3_loads()
    path = nearby_path(2)
    start = model.solve(path[0], loads)
    step = cc.codegen.warm_step_function(model, CodegenSettings(warm_chord_iterations=0))
    q, w, p = model.encode(path[1], loads)
    bad_jacobian = 100.0 * np.eye(model.n_unknowns)
    named = dict(zip(step.name_out(), step.call([q, w, p, start.unknowns, bad_jacobian])))
    python = model.solve(path[1], loads, guess=start.unknowns)
    assert int(scalar(named["stage"])) == 2 and scalar(named["converged"]) == 1.0
    np.testing.assert_allclose(np.asarray(named["z"]).ravel(), python.unknowns, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(named["tip_position"]).ravel(), python.tip_position, rtol=0, atol=1e-12)
    exact = np.asarray(model.shooting_jacobian_function(python.unknowns, q, w, p))
    np.testing.assert_allclose(np.asarray(named["jacobian"]), exact, rtol=0, atol=1e-12 * np.abs(exact).max())
    # One chord step with a wrong J is not enough: stage 0 must not claim convergence.
    step = cc.codegen.warm_step_function(model, CodegenSettings(warm_chord_iterations=1))
    named = dict(zip(step.name_out(), step.call([q, w, p, start.unknowns, bad_jacobian])))
    assert int(scalar(named["stage"])) >= 1 and scalar(named["converged"]) == 1.0
    np.testing.assert_allclose(np.asarray(named["tip_position"]).ravel(), python.tip_position, rtol=0, atol=1e-9)


def test_warm_step_reports_failure(model):
    # Every stage too weak for a cold loaded start: the flag must say so.
    weak = CodegenSettings(warm_chord_iterations=1, max_iter=1, continuation=False)
    step = cc.codegen.warm_step_function(model, weak)
    q, w, p = model.encode(mild_actuation(), cc.presets.table3_loads())
    zeros = np.zeros(model.n_unknowns)
    named = dict(zip(step.name_out(), step.call([q, w, p, zeros, np.zeros((zeros.size, zeros.size))])))
    # stage 3 ran too: the zero guess is an ordinary guess, and its full solve (stage 2) failed
    assert scalar(named["converged"]) == 0.0 and int(scalar(named["stage"])) == 3
    assert not scalar(named["residual_norm"]) <= 1e-9
    with pytest.raises(ValueError, match="warm_chord_iterations"):
        CodegenSettings(warm_chord_iterations=-1)


def det_sign(model, z, q, w, p) -> float:
    return float(np.sign(np.linalg.det(np.asarray(model.shooting_jacobian_function(z, q, w, p)))))


def test_fallback_ramp_rejects_a_jump_to_another_branch(model):
    # One of the Table 4 study's random configurations: a 1-stage ramp (unloaded, then the full
    # Table 3 forces in one fast_newton solve) reaches a root (residual <= tol) on ANOTHER
    # equilibrium than the Python continuation (tip ~75 mm away, det sign of the shooting Jacobian
    # flipped). The branch check must not call that converged; with 8 stages the ramp follows the
    # branch and agrees with Python.
    actuation = COLD_HEAVY_ACTUATIONS[0]
    loads = cc.presets.table3_loads()
    python = model.solve(actuation, loads)
    assert python.converged
    q, w, p = model.encode(actuation, loads)
    z0 = model.default_guess(q, w, p)
    jump = solve_functions(model, CodegenSettings(max_continuation_solves=1))["solve"]
    named = dict(zip(jump.name_out(), jump.call([q, w, p, z0, 1])))
    assert float(named["load_continuation"]) == 1.0
    tip_gap = np.linalg.norm(np.asarray(named["tip_position"]).ravel() - python.tip_position)
    # the jump this test is about happens: a root, elsewhere, with the other det sign ...
    assert float(named["residual_norm"]) <= 1e-9 and tip_gap > 1e-2
    assert det_sign(model, named["z"], q, w, p) == -det_sign(model, python.unknowns, q, w, p) == -model.reference_det_sign
    # ... and it is not called converged
    assert float(named["converged"]) == 0.0
    assert int(float(named["status"])) in (cc.SolveStatus.UNSTABLE, cc.SolveStatus.BRANCH_CHANGED)
    ramp = solve_functions(model, CodegenSettings())["solve"]
    named = dict(zip(ramp.name_out(), ramp.call([q, w, p, z0, 1])))
    assert float(named["converged"]) == 1.0
    np.testing.assert_allclose(np.asarray(named["tip_position"]).ravel(), python.tip_position, rtol=0, atol=1e-9)


@pytest.mark.parametrize("stages", [1, 64])
def test_fallback_is_the_reference_continuation(model, stages):
    # Where the fallback ran, the generated ramp is an independent numpy loop of its rules
    # (tests/references.py: step control and acceptance rules) with the generated correctors
    # (Broyden from the Jacobian at the last root, then fast_newton: policy.broyden) and
    # ``max_continuation_solves`` as its solve budget: the same stages are accepted, so the same
    # root and the same status (BRANCH_CHANGED where the ramp fell short).
    settings = CodegenSettings(max_continuation_solves=stages, coarse_continuation=False)
    solve = solve_functions(model, settings)["solve"]
    newton = cc.codegen.rootfinder(model, settings)
    corrector = quasi_newton(model, settings, cc.codegen.rootfinder(model, settings, max_iter=settings.corrector_max_iter))
    unloaded_solve = quasi_newton(model, settings, newton)
    inverse = dense_inverse(model.name, model.n_unknowns)
    loads = cc.presets.table3_loads()
    actuations = ACTUATIONS + [COLD_HEAVY_ACTUATIONS[1]]
    fallbacks = 0

    def correct(z, q, w, jacobian):
        z = np.asarray(corrector(z, inverse(jacobian), q, w, p)).ravel()
        return z, is_converged(residual_norm(model.residual_function(z, q, w, p), z), settings.tolerance)

    for actuation in actuations:
        q, w, p = model.encode(actuation, loads)
        named = dict(zip(solve.name_out(), solve.call([q, w, p, model.default_guess(q, w, p), 1])))
        if float(named["load_continuation"]) != 1.0:
            continue
        fallbacks += 1
        w_free = model.unloaded_load_vector(loads)
        z_start = model.default_guess(q, w, p)
        jacobian0 = np.asarray(model.shooting_jacobian_function(z_start, q, w_free, p), dtype=float)
        z_free = np.asarray(unloaded_solve(z_start, inverse(jacobian0), q, w_free, p)).ravel()
        assert is_converged(residual_norm(model.residual_function(z_free, q, w_free, p), z_free), settings.tolerance)
        z_end, completed = reference_load_continuation(model, correct, z_free, q, w_free, w, p, settings)
        z = np.asarray(newton(z_end, q, w, p)).ravel()
        norm = residual_norm(model.residual_function(z, q, w, p), z)
        if not np.isfinite(norm):  # the final solve diverged: the solve returns its start, zeros
            z = model.default_guess(q, w, p)
            norm = residual_norm(model.residual_function(z, q, w, p), z)
        np.testing.assert_allclose(np.asarray(named["z"]).ravel(), z, rtol=0, atol=1e-10)
        expected = status_from_values(residual_ok=is_converged(norm, settings.tolerance), finite=bool(np.isfinite(norm)),
                                      sign_ok=det_sign(model, z, q, w, p) == model.reference_det_sign,
                                      ramp_failed=not completed)
        assert int(named["status"]) == int(expected)
        assert float(named["converged"]) == float(expected is cc.SolveStatus.CONVERGED)
        assert int(named["solves"]) >= 2  # the unloaded solve, the ramp's stages, the final solve
    assert fallbacks >= 2


TWIN_MODELS = {
    "cosserat": lambda robot: cc.CosseratModel(robot, steps_per_segment=8, point_force_slots=0),
    "pcs": lambda robot: cc.PCSModel(robot, pieces_per_section=5, order=2, point_force_slots=0, coarse_twin=True),
}


@pytest.mark.parametrize("kind, actuation", [("cosserat", a) for a in ACTUATIONS[-1:] + [COLD_HEAVY_ACTUATIONS[0]]]
                         + [("pcs", a) for a in COLD_HEAVY_ACTUATIONS])
def test_generated_coarse_twin_ramp_lands_where_the_models_own_ramp_does(table2, kind, actuation):
    # The generated fallback ramps the load on the coarse twin (Cosserat-2; PCS order 2 at 2
    # pieces) and polishes on the model; it must land on the root of the ramp on the model itself,
    # with its status, and so must its own fallback (every polish refused: max_polish_distance
    # tiny). The VM evaluates the same solve Functions as the C.
    model = TWIN_MODELS[kind](table2)
    assert model.continuation_model is not None
    loads = cc.presets.table3_loads()
    q, w, p = model.encode(actuation, loads)
    z0 = model.default_guess(q, w, p)
    results = {}
    for label, settings in (("twin", CodegenSettings()), ("own", CodegenSettings(coarse_continuation=False)),
                            ("refused", CodegenSettings(max_polish_distance=1e-12))):
        solve = solve_functions(model, settings)["solve"]
        results[label] = dict(zip(solve.name_out(), solve.call([q, w, p, z0, 1])))
    own = np.asarray(results["own"]["z"]).ravel()
    # the refused twin falls back to exactly the model's own ramp (the same operations, bit for
    # bit); the accepted one came another way (another rounding of the same root)
    np.testing.assert_array_equal(np.asarray(results["refused"]["z"]).ravel(), own)
    assert not np.array_equal(np.asarray(results["twin"]["z"]).ravel(), own)
    for label in ("twin", "refused"):
        assert float(results[label]["load_continuation"]) == 1.0
        assert int(results[label]["status"]) == int(results["own"]["status"]) == int(cc.SolveStatus.CONVERGED)
        # the same root, to its convergence tolerance
        np.testing.assert_allclose(np.asarray(results[label]["z"]).ravel(), own, rtol=0,
                                   atol=1e-10 * max(1.0, np.abs(own).max()))
    with cc.codegen.backend.using("vm"):
        python = model.solve(actuation, loads)
    assert python.status is cc.SolveStatus.CONVERGED
    np.testing.assert_allclose(np.asarray(results["twin"]["tip_position"]).ravel(), python.tip_position, atol=1e-10)


def test_cold_start_under_a_large_load_follows_the_load(build_dir):
    """A cold generated solve under the Table 3 forces (load number ~ 40): direct fast_newton from
    the zero guess converges here to another branch (no branch test possible there), so the
    generated solve follows the load like the Python solve and lands on the Python root."""
    model = cc.PCSModel(cc.presets.table2(), pieces_per_section=5, order=2, point_force_slots=0)
    actuation = COLD_HEAVY_ACTUATIONS[0]
    loads = cc.presets.table3_loads()
    assert model.load_number(actuation, loads) > CodegenSettings().cold_start_load_number
    python = model.solve(actuation, loads)
    assert python.converged
    generated = cc.codegen.generate(model, build_dir)
    cold = generated.solve(actuation, loads)
    assert cold.converged and cold.strategy == "fast-newton+load-continuation"
    np.testing.assert_allclose(cold.tip_position, python.tip_position, atol=1e-9)
    # the compiled Solution carries the extras the Python one does (the piece-angle guard)
    assert cold.extras["max_piece_angle"] == pytest.approx(python.extras["max_piece_angle"], rel=1e-9)
    # Without the policy the direct attempt reaches a root on another branch: the branch test
    # (det sign of the shooting Jacobian) says UNSTABLE, and with the fallback on it follows the load.
    q, w, p = model.encode(actuation, loads)
    z0 = model.default_guess(q, w, p)
    bare = solve_functions(model, CodegenSettings(cold_start_load_number=float("inf"), continuation=False))
    direct = dict(zip(bare["solve_tip"].name_out(), bare["solve_tip"].call([q, w, p, z0, 1])))
    assert float(direct["residual_norm"]) <= 1e-9 and int(direct["status"]) == cc.SolveStatus.UNSTABLE
    assert np.linalg.norm(np.asarray(direct["tip_position"]).ravel() - python.tip_position) > 1e-3
    trusting = cc.codegen.generate(model, build_dir, settings=CodegenSettings(cold_start_load_number=float("inf")))
    followed = trusting.solve(actuation, loads)
    assert followed.converged and followed.strategy == "fast-newton+load-continuation"
    np.testing.assert_allclose(followed.tip_position, python.tip_position, atol=1e-9)


def test_cold_solve_follows_the_load_where_python_does():
    """A random Table 2 configuration under forces up to 2x the Table 3
    magnitudes (load number 83) converges in Python by load continuation; the fixed 32-stage ramp
    of the generated solve gave up on it, the adaptive ramp follows it to the same root."""
    model = cc.PCSModel(cc.presets.table2())
    actuation = cc.Actuation.from_q([-2.7981292357114844, -2.351026101393322, 2.5420999301003544,
                                     0.12455776676607305, 0.09426667383243377, 0.08991120785386927])
    loads = cc.Loads(tip_forces={0: (-0.002815667280666131, 0.14910143172358753, 0.04883994177087767),
                                 1: (-0.06008670683086771, 0.12726640729117414, -0.04627290603287484),
                                 2: (-0.09915781000968753, 0.04628658783998874, -0.3790144016710131)})
    python = model.solve(actuation, loads)
    assert python.converged and python.strategy == "fast-newton+load-continuation"
    q, w, p = model.encode(actuation, loads)
    solve = solve_functions(model)["solve"]
    named = dict(zip(solve.name_out(), solve.call([q, w, p, model.default_guess(q, w, p), 1])))
    assert int(named["status"]) == cc.SolveStatus.CONVERGED and float(named["load_continuation"]) == 1.0
    np.testing.assert_allclose(np.asarray(named["tip_position"]).ravel(), python.tip_position, rtol=0, atol=1e-9)
