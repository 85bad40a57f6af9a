"""Shared fixtures and tolerances of the suite.

The fixtures are the paper's robots and configurations every layer's tests use, and the models
more than one test module solves on, built once per session (building a graph is most of a small
test's time; no test changes a shared model). Closed-form references are not here: they live in
``tests/references.py`` only. Import a tolerance as ``from tests.conftest import ROUND_OFF`` (or
relatively).
"""

from __future__ import annotations

import os

import pytest

# The suite runs model.solve in CasADi's VM unless told otherwise: a compiled backend builds a
# library per model (10-70 s each). tests/codegen/test_backend.py tests the compiled path on one
# small model; CTR_CASADI_BACKEND=auto python -m pytest runs everything compiled. Set before
# ctr_casadi is imported (the backend reads it on first use).
os.environ.setdefault("CTR_CASADI_BACKEND", "vm")
# The libraries the suite compiles are compiled at -O1: half the compile time of the default -O3
# (PCS order 2, 5 pieces: 10 s against 21 s), the same IEEE arithmetic (no -ffast-math, no FMA
# on the x86-64 baseline), so the same numbers; the suite checks correctness, never speed.
os.environ.setdefault("CTR_CASADI_CFLAGS", "-O1 -fPIC -shared")

import ctr_casadi as cc  # noqa: E402

# --- tolerances ------------------------------------------------------------------------------
#: Round-off: one quantity computed by two sequences of floating-point operations (a CasADi graph
#: and numpy, a sum in another order) agrees to a few ulp of its scale. Relative to O(1) values
#: (or as an absolute tolerance in m and N on robots of ~0.1 m and ~0.1 N); far above 1e-16,
#: far below any physical term the tests check (the smallest, a tube's weight over 1 mm, ~6e-6 N).
ROUND_OFF = 1e-12

#: PCS and PCC pieces are exact arcs (matrix exponentials in closed form), so against the
#: closed-form chain of arcs in tests/references.py only round-off separates them [m, rad].
EXACT_ARC = 1e-12

#: Two solves of one equilibrium, each converged to the default solver tolerance (max-abs residual
#: 1e-9, residuals in m and 1/m), agree in position and shape to about that tolerance [m].
SAME_ROOT = 1e-9

#: Solver settings for finite differences and convergence orders: the residual (1e-12) must be far
#: below the differences the test measures (central differences with h = 1e-6, RK4 tip changes
#: between step counts of ~1e-10 m), or the solver's own error would be measured.
TIGHT_SOLVER = cc.SolverSettings(tolerance=1e-12)


#: Two Table 4 study configurations under which the Table 3 forces are hard cold starts: direct
#: fast_newton from the zero guess reaches another branch at the first (PCS o2, 5 pieces), and a
#: 1-stage load ramp jumps to another equilibrium at the second; both need the load followed.
COLD_HEAVY_ACTUATIONS = (
    cc.Actuation(alpha=(-2.678264201672166, -0.14974738654044417, -0.44899888416167677),
                 beta=(0.13505206498983507, 0.09030774232833469, 0.08934478294781344)),
    cc.Actuation(alpha=(-0.6487270256316182, -1.8713330559425263, 2.7514389445205287),
                 beta=(0.12262430074431285, 0.09066593384427286, 0.08796575038823914)),
)


def is_root(solution) -> bool:
    """A solution whose residual met the tolerance, stable or not (status CONVERGED or
    UNSTABLE). Accuracy comparisons between models are made at a root whatever its stability;
    where they are, the tests also check that the models agree on ``stable``."""
    return solution.status in (cc.SolveStatus.CONVERGED, cc.SolveStatus.UNSTABLE)


# --- robots, actuations, loads (frozen dataclasses: safe to share) -------------------------
@pytest.fixture(scope="session")
def table2():
    """The paper's three-tube simulation robot (Table 2)."""
    return cc.presets.table2()


@pytest.fixture(scope="session")
def table5():
    """The paper's two-tube experimental robot (Table 5)."""
    return cc.presets.table5()


@pytest.fixture(scope="session")
def demo_actuation():
    """alpha = (0, pi/2, pi), beta = (0.12, 0.07, 0.06) m on the Table 2 robot (the README demo)."""
    return cc.presets.demo_actuation()


@pytest.fixture(scope="session")
def table3_loads():
    """The Table 3 tip forces on the three tubes of the Table 2 robot."""
    return cc.presets.table3_loads()


# --- models shared by several test modules -------------------------------------------------
@pytest.fixture(scope="session")
def table2_cosserat(table2):
    """Cosserat model of the Table 2 robot, 40 RK4 steps per segment (~1e-12 m truncation on the
    unloaded arcs), default solver settings."""
    return cc.CosseratModel(table2, steps_per_segment=40)


@pytest.fixture(scope="session")
def table5_cosserat(table5):
    """Coarse Cosserat model of the Table 5 robot, 10 RK4 steps per segment: the paths, Rerun
    recordings and figures test what is done with shapes, not their accuracy."""
    return cc.CosseratModel(table5, steps_per_segment=10)


# --- generated code ------------------------------------------------------------------------
@pytest.fixture(scope="session")
def build_dir(tmp_path_factory):
    """One folder for generated C per session, under pytest's base temp folder: test modules that
    build the same library share it (the build cache is keyed by the generated code)."""
    return tmp_path_factory.getbasetemp() / "ctr_casadi_build"


@pytest.fixture
def compiled(build_dir):
    """The compiled backend for one test, building in the session's folder (the suite's default,
    the VM, restored after)."""
    previous = cc.codegen.backend.configure(backend="c", build_dir=str(build_dir))
    yield
    cc.codegen.backend.configure(previous)


# --- issue 20's cantilever -------------------------------------------------------------------
#: A straight rod (OD 0.5 mm, 100 mm, E 70 GPa) under 0.5 N along +x at its tip, F l^2 / EI = 23:
#: the load path ends at LOAD_PATH_TIP_MM (x, z); direct Newton from a zero guess lands on a
#: looped, unstable root at LOOPED_TIP_MM (tests/models/test_certificate.py, test_cold_resolve.py,
#: tests/runtime/test_served_library.py).
LOAD_PATH_TIP_MM, LOOPED_TIP_MM = (87.84, 29.30), (-18.42, 16.21)


@pytest.fixture(scope="session")
def looping_rod():
    """Cosserat-40 model of issue 20's rod (module comment above)."""
    robot = cc.Robot((cc.Tube(0.0, 0.5e-3, 0.1, 0.0, 0.0, 70e9, 26e9),))
    return cc.CosseratModel(robot, steps_per_segment=40)


@pytest.fixture(scope="session")
def looping_rod_problem():
    """(actuation, loads) of issue 20's rod: no rotation or translation, 0.5 N along +x."""
    return cc.Actuation((0.0,), (0.0,)), cc.Loads(tip_forces={0: (0.5, 0.0, 0.0)})
