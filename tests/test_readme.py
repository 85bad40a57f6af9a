"""Every fenced Python block of the README and of the docs pages that carry examples runs as
written, on its own, in a fresh namespace (from an empty working folder, so that whatever a block
writes lands in a temporary folder). docs/your-robot.md, whose blocks build on each other and
run commands, has its own test (tests/test_your_robot.py)."""

import contextlib
import io
import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ("README.md", "docs/solving.md", "docs/generated-c.md")
BLOCKS = [(page, k, block) for page in PAGES
          for k, block in enumerate(re.findall(r"^```python\n(.*?)^```", (ROOT / page).read_text(), flags=re.S | re.M))]


def test_the_pages_have_python_blocks():
    assert {page for page, _, _ in BLOCKS} == set(PAGES)


@pytest.mark.slow
@pytest.mark.parametrize("page, index, block", BLOCKS, ids=[f"{page}-{k}" for page, k, _ in BLOCKS])
def test_block_runs_as_written(page, index, block, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples").symlink_to(ROOT / "examples")   # blocks read examples/robots/*.toml
    monkeypatch.setenv("CTR_CASADI_BUILD_DIR", os.environ.get("CTR_CASADI_BUILD_DIR", str(tmp_path / "build")))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(block, f"{page} block {index}", "exec"), {"__name__": "__readme__"})
    assert printed.getvalue().strip(), "a documented block should show its result (print it)"
