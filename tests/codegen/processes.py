"""Running the same Python script in several processes at once (the build-cache races).

A race test must show that the processes raced: ``RACE_PRELUDE`` (put it at the top of the
script) makes every process hold ``build.compile_library`` until all of them have entered it,
so each one is inside a build at the same time as the others (none can publish before the
others have looked into the cache and started their own), and records each call's start and end
(wall clock); ``assert_overlapped`` checks the intervals of the processes overlap."""

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
BARRIER_ENV = "CTR_CASADI_TEST_BARRIER"

RACE_PRELUDE = f'''
import os, time
import ctr_casadi.codegen.build as _build
_compile, COMPILES = _build.compile_library, []

def _all_compiling(*args, **kwargs):
    folder, count = os.environ["{BARRIER_ENV}"].split(os.pathsep)
    start = time.time()
    result = _compile(*args, **kwargs)
    tag = f"{{len(COMPILES)}}-"
    open(os.path.join(folder, tag + str(os.getpid())), "w").close()
    deadline = time.monotonic() + 120
    while sum(name.startswith(tag) for name in os.listdir(folder)) < int(count):
        if time.monotonic() > deadline:
            raise RuntimeError("the other processes never entered a build: no race")
        time.sleep(0.005)
    COMPILES.append((start, time.time()))
    return result

_build.compile_library = _all_compiling
'''


def run_at_once(script: str, *args: str, count: int = 2, timeout: float = 600, barrier: Path | None = None) -> list[dict]:
    """Start ``count`` processes of ``python -c script args`` together (the repository on
    PYTHONPATH); each must succeed; returns the JSON of each one's last stdout line.
    ``barrier``: an empty folder for ``RACE_PRELUDE``'s meeting point."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    if barrier is not None:
        env[BARRIER_ENV] = f"{barrier}{os.pathsep}{count}"
    processes = [subprocess.Popen([sys.executable, "-c", script, *args], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, env=env) for _ in range(count)]
    results = []
    for process in processes:
        stdout, stderr = process.communicate(timeout=timeout)
        assert process.returncode == 0, stderr
        results.append(json.loads(stdout.strip().splitlines()[-1]))
    return results


def assert_overlapped(intervals: list[list[float]]) -> None:
    """The (start, end) intervals, one per process, have a common instant."""
    assert len(intervals) >= 2
    latest_start, earliest_end = max(start for start, _ in intervals), min(end for _, end in intervals)
    assert latest_start < earliest_end, f"the processes did not overlap: {intervals}"
