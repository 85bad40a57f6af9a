"""The build folder: one consistent build when processes generate the same library at once."""

import json
from pathlib import Path

from ctr_casadi.codegen.build import BUILD_INFO, Build, publish, read_build

from .processes import run_at_once

GENERATE = """
import json, sys
import ctr_casadi as cc
model = cc.PCSModel(cc.presets.table2(), pieces_per_section=2, point_force_slots=0)
# -O0: the race is about the folder, not the code; it compiles several times faster.
generated = cc.codegen.generate(model, out_dir=sys.argv[1], with_jacobians=False, with_warm_step=False,
                                cflags=("-O0", "-fPIC", "-shared"))
solution = generated.solve(cc.Actuation(alpha=(0.0, 0.4, 0.8), beta=(0.12, 0.07, 0.06)))
print(json.dumps({"directory": str(generated.directory), "rebuilt": generated.rebuilt,
                  "converged": bool(solution.converged)}))
"""


def test_two_processes_generating_at_once_leave_one_build(tmp_path):
    out = tmp_path / "builds"
    results = run_at_once(GENERATE, str(out))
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
