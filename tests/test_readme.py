"""Every fenced Python block of the README runs as written, on its own, in a fresh namespace
(from an empty working folder, so that whatever a block writes lands in a temporary folder)."""

import contextlib
import io
import os
import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", README.read_text(), flags=re.S | re.M)


def test_the_readme_has_python_blocks():
    assert len(BLOCKS) >= 2


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_block_runs_as_written(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("CTR_CASADI_BUILD_DIR", os.environ.get("CTR_CASADI_BUILD_DIR", str(tmp_path / "build")))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(BLOCKS[index], f"README.md block {index}", "exec"), {"__name__": "__readme__"})
    assert printed.getvalue().strip(), "a README block should show its result (print it)"
