"""Running the same Python script in several processes at once (the build-cache races)."""

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def run_at_once(script: str, *args: str, count: int = 2, timeout: float = 600) -> list[dict]:
    """Start ``count`` processes of ``python -c script args`` together (the repository on
    PYTHONPATH); each must succeed; returns the JSON of each one's last stdout line."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    processes = [subprocess.Popen([sys.executable, "-c", script, *args], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, env=env) for _ in range(count)]
    results = []
    for process in processes:
        stdout, stderr = process.communicate(timeout=timeout)
        assert process.returncode == 0, stderr
        results.append(json.loads(stdout.strip().splitlines()[-1]))
    return results
