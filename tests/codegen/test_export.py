"""``cc.codegen.export``: a folder a C project builds with CMake alone, whose example solves the
exported robot as the Python solve does, with stable file names and no library unless asked."""

import shutil
import subprocess

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen.export import default_actuation, export_files

from ..conftest import SAME_ROOT

LOADS = cc.Loads(tip_forces={0: (0.0, 0.05, -0.02)}, tip_moment=(0.0, 0.0, 1e-4))


@pytest.fixture(scope="module")
def robot():
    return cc.Robot([cc.Tube(0.0008, 0.0010, 0.10, 0.05, 10.0, 60e9, 23e9, name="inner"),
                     cc.Tube(0.0012, 0.0015, 0.05, 0.05, 5.0, 60e9, 23e9, name="outer")], name="test pair")


@pytest.fixture(scope="module")
def model(robot):
    return cc.PCSModel(robot, pieces_per_section=1, order=2, point_force_slots=0)


@pytest.fixture(scope="module")
def exported(model, tmp_path_factory):
    directory = tmp_path_factory.mktemp("export") / "robot"
    return cc.codegen.export(model, directory, loads=LOADS, build_dir=tmp_path_factory.mktemp("empty_cache"))


def parse(stdout: str) -> dict:
    return {line.split()[0]: [float(v) for v in line.split()[1:]] for line in stdout.splitlines() if line.strip()}


STATES_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include "ctr_robot_controller.h"
int main(void) {  /* print the dense states of the example's solve, one number a line */
  double q[CTR_ROBOT_N_Q], w[CTR_ROBOT_N_W], z0[CTR_ROBOT_N_Z] = {0}, z[CTR_ROBOT_N_Z], status;
  for (int k = 0; k < CTR_ROBOT_N_Q; ++k) if (scanf("%lf", &q[k]) != 1) return 2;
  for (int k = 0; k < CTR_ROBOT_N_W; ++k) if (scanf("%lf", &w[k]) != 1) return 2;
  double *states = malloc(sizeof(double) * CTR_ROBOT_STATE_ROWS * CTR_ROBOT_N_NODES);
  for (int k = 0; k < CTR_ROBOT_STATE_ROWS * CTR_ROBOT_N_NODES; ++k) states[k] = 12345.0;  /* not zeros */
  ctr_robot_workspace ws;
  if (ctr_robot_workspace_init_solve(&ws)) return 2;
  if (ctr_robot_solve_shape(&ws, q, w, ctr_robot_design, z0, 1.0, z, NULL, NULL, states, NULL, NULL, NULL, &status, NULL))
    return 2;
  for (int k = 0; k < CTR_ROBOT_STATE_ROWS * CTR_ROBOT_N_NODES; ++k) printf("%.17g\n", states[k]);
  return (int)status;
}
"""


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake is not on PATH: the exported CMakeLists.txt cannot be built")
def test_exported_example_builds_with_cmake_and_solves_like_python(exported, model, robot):
    directory = exported.directory
    build = directory / "build"
    subprocess.run(["cmake", "-S", str(directory), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"], check=True,
                   capture_output=True, text=True)
    subprocess.run(["cmake", "--build", str(build)], check=True, capture_output=True, text=True)
    run = subprocess.run([str(build / "example")], capture_output=True, text=True, timeout=60)
    out = parse(run.stdout)
    actuation = default_actuation(robot)
    python = model.solve(actuation, LOADS)
    assert python.converged and run.returncode == 0, run.stdout + run.stderr
    np.testing.assert_allclose(out["tip_position_m"], python.tip_position, rtol=0, atol=SAME_ROOT)
    assert int(out["status"][0]) == int(python.status) and out["converged"] == [1.0]
    # the state matrix, spread from its nonzeros in place: its last node is the tip, at l_1
    np.testing.assert_array_equal(out["backbone_end_m"], out["tip_position_m"])
    length = robot.tubes[0].straight_length + robot.tubes[0].curved_length
    assert out["tip_arc_length_m"][0] == pytest.approx(length - actuation.beta[0], abs=1e-15)
    # ... and every entry equals the graph's states at the C root (the graph in the VM)
    (directory / "states.c").write_text(STATES_C)
    executable = build / "states"
    subprocess.run(["gcc", "-O0", str(directory / "states.c"), "-I", str(directory), "-L", str(build),
                    "-lctr_robot", "-lm", "-o", str(executable)], check=True, capture_output=True, text=True)
    q, w, p = model.encode(actuation, LOADS)
    numbers = "\n".join(f"{v:.17g}" for v in np.concatenate([q, w]))
    states = subprocess.run([str(executable)], input=numbers, capture_output=True, text=True, timeout=60)
    assert states.returncode == 0, states.stderr
    c_states = np.array([float(v) for v in states.stdout.split()])
    graph = model.graph.call({"z": python.unknowns, "q": q, "w": w, "p": p})
    expected = np.asarray(graph["states"]).ravel(order="F")
    np.testing.assert_allclose(c_states, expected, rtol=0, atol=SAME_ROOT)


def test_export_names_are_stable_and_no_library_is_compiled(exported, model, tmp_path):
    names = [f.name for f in exported.files]
    assert names == list(export_files("ctr_robot"))
    written = {p.name for p in exported.directory.iterdir() if p.is_file()} - {"states.c"}  # the other test's file
    assert written == set(names)
    assert exported.library is None and not list(exported.directory.glob("*.so"))
    again = cc.codegen.export(model, tmp_path / "again", loads=LOADS, build_dir=tmp_path / "cache")
    assert [f.name for f in again.files] == names and not list(again.directory.glob("*.so"))
    for a, b in zip(exported.files, again.files):
        assert a.read_bytes() == b.read_bytes(), a.name  # the same model: the same files
    assert not (tmp_path / "cache").exists()  # nothing built in the cache without compile=True


def test_exported_header_carries_the_design_and_the_cached_one_does_not(exported, model):
    header = (exported.directory / "ctr_robot_controller.h").read_text()
    design = ", ".join(f"{v:.17g}" for v in model.robot.design_vector())
    assert f"static const double ctr_robot_design[{model.design_layout.size}] = {{{design}}};" in header
    assert "ctr_robot_solve_shape" in header and "CTR_ROBOT_STATE_ROWS" in header
    plan = cc.codegen.plan_library(model, "ctr_robot", cc.codegen.backend.codegen_settings(model))
    cached = cc.codegen.controller_header(model, "ctr_robot", plan.controller_functions, plan.settings)
    assert "ctr_robot_design" not in cached and "solve_shape" not in cached


@pytest.mark.parametrize("arguments, field", [
    ({"name": "3robot"}, "name"),
    ({"name": "robot-x"}, "name"),
    ({"compile": "yes"}, "compile"),
    ({"actuation": cc.Actuation(alpha=(0.0, 0.0), beta=(0.01, 0.02))}, "beta"),
])
def test_export_rejects_bad_input_before_writing(model, tmp_path, arguments, field):
    with pytest.raises(ValueError, match=field):
        cc.codegen.export(model, tmp_path / "out", **arguments)
    assert not (tmp_path / "out").exists()


def test_export_refuses_a_file_as_directory(model, tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="directory"):
        cc.codegen.export(model, tmp_path / "file")


def test_compiled_export_copies_the_cached_build_and_a_later_export_reuses_its_sources(model, tmp_path):
    settings = cc.codegen.CodegenSettings(with_jacobians=False, with_warm_step=False, cflags=("-O0", "-fPIC", "-shared"))
    cache, directory = tmp_path / "cache", tmp_path / "robot"
    compiled = cc.codegen.export(model, directory, compile=True, settings=settings, build_dir=cache)
    [build] = list(cache.iterdir())
    assert compiled.library == directory / "libctr_robot.so" and compiled.library.is_file()
    assert compiled.sources_from == build
    assert (directory / "ctr_robot.c").read_bytes() == (build / "ctr_robot.c").read_bytes()
    generated = cc.codegen.GeneratedModel.from_build(model, cc.codegen.build.read_build(build, "ctr_robot"), settings,
                                                     cc.codegen.plan_library(model, "ctr_robot", settings).function_names)
    assert generated.solve(default_actuation(model.robot), LOADS).converged
    again = cc.codegen.export(model, directory, settings=settings, build_dir=cache)
    assert again.sources_from == build and again.library is None
    assert not list(directory.glob("*.so"))  # the earlier export's library is removed, not left stale
