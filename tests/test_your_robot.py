"""docs/your-robot.md runs as written: its blocks, in order, from one empty folder.

``toml`` blocks whose first line is ``# file: NAME`` are written to NAME; ``bash`` blocks run in
bash with ``set -euo pipefail`` (their exit status must be 0); ``python`` blocks run one after the
other in one namespace (the tutorial builds on what came before). Then the files the tutorial
says it made are checked, and the numbers it printed are compared with the library's own."""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "your-robot.md"
BLOCKS = re.findall(r"^```(\w+)\n(.*?)^```", PAGE.read_text(), flags=re.S | re.M)


def run_block(language: str, text: str, namespace: dict, folder: Path, index: int) -> str:
    if language == "toml":
        first, _, body = text.partition("\n")
        name = re.fullmatch(r"# file: (\S+)", first.strip())
        assert name, f"block {index}: a toml block starts with '# file: NAME'"
        (folder / name.group(1)).write_text(body)
        return ""
    if language == "bash":
        done = subprocess.run(["bash", "-c", "set -euo pipefail\n" + text], cwd=folder, capture_output=True,
                              text=True, timeout=600)
        assert done.returncode == 0, f"block {index} failed ({done.returncode}):\n{text}\n{done.stderr[-3000:]}"
        return done.stdout
    if language == "python":
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(compile(text, f"your-robot.md block {index}", "exec"), namespace)
        return printed.getvalue()
    raise AssertionError(f"block {index}: no rule to run a {language!r} block")


def test_the_page_has_every_kind_of_block():
    assert {language for language, _ in BLOCKS} == {"toml", "bash", "python"}


@pytest.mark.slow
def test_the_tutorial_runs_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CTR_CASADI_BUILD_DIR", os.environ.get("CTR_CASADI_BUILD_DIR", str(tmp_path / "build")))
    namespace = {"__name__": "__tutorial__"}
    outputs = [run_block(language, text, namespace, tmp_path, k) for k, (language, text) in enumerate(BLOCKS)]
    for made in ("myrobot.toml", "shape.png", "shape.rrd", "path.csv", "path_out.csv", "path.png", "path.rrd",
                 "myrobot_c/CMakeLists.txt", "myrobot_c/myrobot.c", "myrobot_c/myrobot_controller.h",
                 "myrobot_c/README.md", "myrobot_remeasured.toml"):
        assert (tmp_path / made).is_file(), f"the tutorial says it makes {made}"
    assert not list((tmp_path / "myrobot_c").glob("*.so")), "export compiles nothing unless asked"

    import ctr_casadi as cc
    robot, sol = namespace["robot"], namespace["sol"]
    assert sol.converged
    # The CLI's JSON (block "solve") is the Python solve of the same configuration.
    solved = next(out for out in outputs if out.lstrip().startswith("{"))
    import json
    assert np.allclose(json.loads(solved)["tip_position"], sol.tip_position, atol=1e-9)
    # The exported example solves its documented configuration (alpha = 0, beta_i = (L_i - L_n)/2,
    # no load: the export's README) in the C of the same graph: the Python solve's tip.
    example = next(out for out in outputs if "tip_position_m" in out)
    tip = [float(x) for x in re.search(r"^tip_position_m (.*)$", example, flags=re.M).group(1).split()]
    lengths = np.array([tube.length for tube in robot.tubes])
    documented = cc.Actuation(alpha=(0.0, 0.0), beta=tuple((lengths - lengths[-1]) / 2))
    expected = cc.PCSModel(robot, pieces_per_section=1, order=4, point_force_slots=0).solve(documented)
    assert re.search(r"^status 0$", example, flags=re.M) and np.allclose(tip, expected.tip_position, atol=1e-9), example
    assert cc.Robot.from_file(tmp_path / "myrobot_remeasured.toml").tubes[0].precurvature == 16.0
