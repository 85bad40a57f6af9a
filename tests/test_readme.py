"""Every fenced Python block of the README and of the docs pages that carry examples runs as
written, on its own, in a fresh namespace (from an empty working folder, so that whatever a block
writes lands in a temporary folder), and shows what the page says it shows: a ``print(...)`` line
whose comment is its output (``# CONVERGED [-60.6  69.5  64.0] mm``: the comment starts with a
number, ``[``, True/False or an upper-case name) must print those words and those numbers to the
comment's last digit. docs/your-robot.md, whose blocks build on each other and run commands, has
its own test (tests/test_your_robot.py)."""

import contextlib
import io
import os
import re
from decimal import Decimal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = ("README.md", "docs/solving.md", "docs/generated-c.md", "docs/calibration.md")
BLOCKS = [(page, k, block) for page in PAGES
          for k, block in enumerate(re.findall(r"^```python\n(.*?)^```", (ROOT / page).read_text(), flags=re.S | re.M))]


#: A print line's comment that states its output (prose comments start otherwise).
OUTPUT_COMMENT = re.compile(r"^\s*print\(.*\)\s+#\s+((?:[-+]?\d|\[|True\b|False\b|[A-Z][A-Z_]{2,}\b).*)$")
TOKEN = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[A-Za-z_]+")


def documented_outputs(block: str) -> list[tuple[int, str]]:
    """(index among the block's print lines, the documented output) for every print line whose
    comment is its output. Only top-level one-line prints are counted, one output line each."""
    prints = [line for line in block.splitlines() if line.startswith("print(")]
    return [(k, match.group(1)) for k, line in enumerate(prints) if (match := OUTPUT_COMMENT.match(line))]


def output_mismatch(documented: str, printed: str) -> str | None:
    """None if ``printed`` has the words of ``documented`` and its numbers to the documented
    digits (half a unit of the last documented digit); else what differs."""
    expected, got = TOKEN.findall(documented), TOKEN.findall(printed)
    if len(expected) != len(got):
        return f"{len(expected)} tokens documented, {len(got)} printed"
    for want, have in zip(expected, got):
        if want[0].isalpha() or have[0].isalpha():
            if want != have:
                return f"{want!r} documented, {have!r} printed"
            continue
        exponent = Decimal(want).as_tuple().exponent
        if abs(Decimal(have) - Decimal(want)) > Decimal(5) * Decimal(10) ** (exponent - 1):
            return f"{want} documented, {have} printed"
    return None


def test_the_pages_have_python_blocks():
    assert {page for page, _, _ in BLOCKS} == set(PAGES)
    # every page states at least one output that its test checks
    assert {page for page, _, block in BLOCKS if documented_outputs(block)} == set(PAGES)


@pytest.mark.parametrize("documented, printed, wrong", [
    ("CONVERGED [-60.6  69.5  64.0] mm", "CONVERGED [-60.60029543  69.51472888  63.99150932] mm", False),
    ("CONVERGED [-60.6  69.5  64.0] mm", "CONVERGED [-60.70029543  69.51472888  63.99150932] mm", True),
    ("CONVERGED [-60.6  69.5  64.0] mm", "UNSTABLE [-60.60029543  69.51472888  63.99150932] mm", True),
    ("True [1.4] (6, 6)", "True [1.4] (6, 12)", True),
    ("[ 0.   0.  -0.1]", "[ 0.   0.  -0.1]", False),
    ("1.4 mm moved", "1.4320533807424578 mm moved", False),
    ("1.4 mm moved", "1.4320533807424578e-3 mm moved", True),
])
def test_output_check_compares_words_and_digits(documented, printed, wrong):
    assert (output_mismatch(documented, printed) is not None) == wrong


@pytest.mark.slow
@pytest.mark.parametrize("page, index, block", BLOCKS, ids=[f"{page}-{k}" for page, k, _ in BLOCKS])
def test_block_runs_as_written(page, index, block, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples").symlink_to(ROOT / "examples")   # blocks read examples/robots/*.toml
    monkeypatch.setenv("CTR_CASADI_BUILD_DIR", os.environ.get("CTR_CASADI_BUILD_DIR", str(tmp_path / "build")))
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(block, f"{page} block {index}", "exec"), {"__name__": "__readme__"})
    lines = printed.getvalue().splitlines()
    assert lines, "a documented block should show its result (print it)"
    prints = sum(line.startswith("print(") for line in block.splitlines())
    assert len(lines) == prints, f"{prints} print lines, {len(lines)} output lines: cannot match them"
    for k, documented in documented_outputs(block):
        problem = output_mismatch(documented, lines[k])
        assert problem is None, f"{page} block {index}, print {k}: documented '{documented}', printed '{lines[k]}': {problem}"


@pytest.mark.slow
def test_the_readme_command_on_a_lab_robot_file_runs(tmp_path):
    """The README's second example: `ctr-casadi solve` on examples/robots/lab_2tube.toml prints one
    JSON object of a converged solve (the suite's VM backend, as every CLI test here)."""
    import json
    import subprocess
    import sys

    block = next(b for b in re.findall(r"^```bash\n(.*?)^```", (ROOT / "README.md").read_text(), flags=re.S | re.M)
                 if "lab_2tube.toml" in b)
    command = block.replace("\\\n", " ").split()
    assert command[0] == "ctr-casadi"
    done = subprocess.run([sys.executable, "-m", "ctr_casadi.cli", *command[1:]], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert result["converged"] and result["status"] == "CONVERGED" and len(result["tip_position"]) == 3
