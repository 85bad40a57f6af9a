"""The build folder: one consistent build when processes generate the same library at once, one
build per model shape (the design is a run-time input), the line a build prints, the default
folder, and inputs rejected before anything is built."""

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.codegen import backend, default_build_dir
from ctr_casadi.codegen.announce import announce_build, build_line
from ctr_casadi.codegen.build import BUILD_INFO, Build, publish, read_build

from ..conftest import SAME_ROOT

from .processes import RACE_PRELUDE, assert_overlapped, run_at_once

GENERATE = RACE_PRELUDE + """
import json, sys
import ctr_casadi as cc
model = cc.PCSModel(cc.presets.table2(), pieces_per_section=2, point_force_slots=0)
# -O0: the race is about the folder, not the code; it compiles several times faster.
generated = cc.codegen.generate(model, out_dir=sys.argv[1], with_jacobians=False, with_warm_step=False,
                                cflags=("-O0", "-fPIC", "-shared"))
solution = generated.solve(cc.Actuation(alpha=(0.0, 0.4, 0.8), beta=(0.12, 0.07, 0.06)))
print(json.dumps({"directory": str(generated.directory), "rebuilt": generated.rebuilt,
                  "converged": bool(solution.converged), "compiles": COMPILES}))
"""


def test_two_processes_generating_at_once_leave_one_build(tmp_path):
    out = tmp_path / "builds"
    (tmp_path / "barrier").mkdir()
    results = run_at_once(GENERATE, str(out), barrier=tmp_path / "barrier")
    # both built the library, at the same time: the race happened
    assert [len(r["compiles"]) for r in results] == [1, 1]
    assert_overlapped([r["compiles"][0] for r in results])
    assert all(r["converged"] for r in results)
    folders = sorted(p.name for p in out.iterdir())
    assert len(folders) == 1, folders  # no temporary or second folder left behind
    assert {r["directory"] for r in results} == {str(out / folders[0])}
    assert sorted(r["rebuilt"] for r in results) == [False, True]  # one published, one reused
    build = read_build(out / folders[0], "ctr_pcs")
    assert build is not None and build.library.is_file() and build.source.stat().st_size == build.info["c_size_bytes"]


def fake_build(folder: Path, name: str, tag: str) -> dict:
    folder.mkdir(parents=True)
    (folder / f"lib{name}.so").write_text(tag)
    info = {"tag": tag}
    (folder / BUILD_INFO).write_text(json.dumps(info))
    return info


def test_publish_keeps_the_first_build(tmp_path):
    final = tmp_path / "lib_0123"
    first = publish(tmp_path / "a.tmp", final, "x", fake_build(tmp_path / "a.tmp", "x", "first"))
    assert first.rebuilt and first.directory == final
    second = publish(tmp_path / "b.tmp", final, "x", fake_build(tmp_path / "b.tmp", "x", "second"))
    assert not second.rebuilt and second.info == {"tag": "first"}
    assert (final / "libx.so").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib_0123"]


def test_unfinished_folders_are_not_trusted(tmp_path):
    final = tmp_path / "lib_0123"
    final.mkdir()
    (final / "x.c").write_text("/* a build that never finished: no build.json */")
    assert read_build(final, "x") is None
    published = publish(tmp_path / "a.tmp", final, "x", fake_build(tmp_path / "a.tmp", "x", "new"))
    assert published.rebuilt and (final / "libx.so").read_text() == "new" and not (final / "x.c").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lib_0123"]
    assert isinstance(read_build(final, "x"), Build)


# --- one build per model shape --------------------------------------------------------------
#: -O0 and the solve only: what is tested is which folder a model lands in, not the code's speed.
SMALL_LIBRARY = {"with_jacobians": False, "with_warm_step": False, "cflags": ("-O0", "-fPIC", "-shared")}


def two_tube_robot(scale: float = 1.0, curvature: float = 10.0):
    return cc.Robot([cc.Tube(0.0008 * scale, 0.0010 * scale, 0.10 * scale, 0.05, curvature, 60e9, 23e9),
                     cc.Tube(0.0012 * scale, 0.0015 * scale, 0.05 * scale, 0.05, 0.5 * curvature, 50e9, 20e9)])


def four_tube_robot():
    diameters = [(0.0008, 0.0010), (0.0012, 0.0015), (0.0017, 0.0020), (0.0022, 0.0025)]
    return cc.Robot([cc.Tube(inner, outer, 0.12 - 0.02 * i, 0.04, 8.0 - i, 60e9, 23e9)
                     for i, (inner, outer) in enumerate(diameters)])


def small_pcs(robot):
    return cc.PCSModel(robot, pieces_per_section=1, order=2, point_force_slots=0)


def test_designs_of_one_shape_share_one_build_and_solve_with_their_own_design(tmp_path):
    out = tmp_path / "builds"
    first, second = small_pcs(two_tube_robot()), small_pcs(two_tube_robot(scale=1.2, curvature=14.0))
    assert not np.array_equal(first.robot.design_vector(), second.robot.design_vector())
    built = cc.codegen.generate(first, out_dir=out, **SMALL_LIBRARY)
    shared = cc.codegen.generate(second, out_dir=out, **SMALL_LIBRARY)
    assert built.rebuilt and not shared.rebuilt and shared.directory == built.directory
    assert [p.name for p in out.iterdir()] == [built.directory.name]
    # the shared library solves the second robot with the second robot's design: as the VM does
    actuation = cc.Actuation(alpha=(0.0, 1.0), beta=(0.02, 0.0))
    loads = cc.Loads(tip_forces={0: (0.0, 0.03, 0.0)})
    vm = second.solve(actuation, loads)  # the suite's backend is the VM (tests/conftest.py)
    c = shared.solve(actuation, loads)
    assert vm.converged and c.converged
    np.testing.assert_allclose(c.tip_position, vm.tip_position, rtol=0, atol=SAME_ROOT)
    other = first.solve(actuation, loads).tip_position
    assert np.linalg.norm(other - c.tip_position) > 1e-3  # not the first robot's answer
    # ... and so does model.solve on the compiled backend served from it
    backend.use_library(second, shared)
    try:
        with backend.using("c"):
            served = second.solve(actuation, loads)
    finally:
        backend.use_library(second, None)
    np.testing.assert_array_equal(served.tip_position, c.tip_position)
    # a 4-tube model is another shape: its own build
    four = cc.codegen.generate(small_pcs(four_tube_robot()), out_dir=out, **SMALL_LIBRARY)
    assert four.rebuilt and sorted(p.name for p in out.iterdir()) == sorted([built.directory.name, four.directory.name])


def test_specialized_libraries_keep_the_design_in_the_hash():
    settings = cc.codegen.CodegenSettings(specialize=True)
    first = cc.codegen.plan_library(small_pcs(two_tube_robot()), None, settings)
    second = cc.codegen.plan_library(small_pcs(two_tube_robot(scale=1.2)), None, settings)
    assert first.digest != second.digest
    runtime = cc.codegen.CodegenSettings()
    assert (cc.codegen.plan_library(small_pcs(two_tube_robot()), None, runtime).digest
            == cc.codegen.plan_library(small_pcs(two_tube_robot(scale=1.2)), None, runtime).digest)


@pytest.mark.parametrize("actuation, guess, field", [
    (cc.Actuation(alpha=(0.0, 0.0), beta=(0.0, 0.02)), None, "beta"),
    (cc.Actuation(alpha=(0.0, 0.0), beta=(0.02, 0.0)), [0.0, 1.0], "guess"),
])
def test_bad_input_is_rejected_before_a_library_is_built(tmp_path, actuation, guess, field):
    model = small_pcs(two_tube_robot())
    previous = backend.configure(backend.backend_settings(), backend="c", build_dir=str(tmp_path / "builds"))
    try:
        with pytest.raises(ValueError, match=field):
            model.solve(actuation, guess=guess)
    finally:
        backend.configure(previous)
    assert not (tmp_path / "builds").exists()
    assert "_compiled_backend" not in model.__dict__


def test_a_build_says_what_it_builds_on_a_line_of_its_own_above_a_progress_bar(tmp_path, monkeypatch):
    import io

    from tqdm import tqdm

    stream = io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    model = small_pcs(two_tube_robot())
    folder = tmp_path / "ctr_pcs_0123456789abcdef"
    with tqdm(total=3, file=sys.stderr, ascii=True) as bar:
        bar.update(1)
        announce_build(model, folder, "ctr_pcs")
        bar.update(1)
    lines = re.split(r"[\r\n]", stream.getvalue())
    line = next(line for line in lines if line.startswith("ctr_casadi: building"))
    assert line == (f"ctr_casadi: building the C library of this pcs model in {folder}: 2 tubes, no build with "
                    "this hash in the cache (generate; 10-70 s, once)")
    assert stream.getvalue().count(line + "\n") == 1  # ends its line; the bar redraws after it
    folder.mkdir()
    assert "unfinished build" in build_line(model, folder, "ctr_pcs", "x")


def test_the_default_build_folder_is_the_users_cache(monkeypatch, tmp_path):
    monkeypatch.delenv("CTR_CASADI_BUILD_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_build_dir() == tmp_path / "ctr_casadi"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")  # the XDG spec: ignored
    assert default_build_dir() == Path.home() / ".cache" / "ctr_casadi"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_build_dir() == Path.home() / ".cache" / "ctr_casadi"
    monkeypatch.setenv("CTR_CASADI_BUILD_DIR", str(tmp_path / "mine"))
    assert default_build_dir() == tmp_path / "mine"
