"""The benchmark's smoke run: every row measured, each time next to its ratio to the baseline,
the machine in the header, the table written to the build folder (never to docs/ unless asked)."""

from ctr_casadi import bench
from ctr_casadi.bench.table import ROWS


def test_quick_benchmark_writes_its_table(tmp_path, tmp_path_factory):
    # The test suite's small Cosserat model: its libraries are the ones the codegen tests build.
    build_dir = tmp_path_factory.getbasetemp() / "ctr_casadi_build"
    docs_before = bench.DOCS_TABLE.read_text()
    output = tmp_path / "benchmark.md"
    table = bench.main(["--quick", "--models", "Cosserat, 4 steps", "--steps", "4", "--batch", "24",
                        "--build-dir", str(build_dir), "--output", str(output)])
    assert output.read_text() == table
    assert bench.DOCS_TABLE.read_text() == docs_before
    assert "logical cores, load average" in table
    lines = {line.split(" | ")[0].lstrip("| "): line for line in table.splitlines() if line.startswith("| ")}
    assert "one C residual evaluation (baseline, `<name>_graph`)" in lines
    assert "(1.0x)" in lines["one C residual evaluation (baseline, `<name>_graph`)"]
    for key, kind in ROWS:
        label = bench.table.LABELS.get(key, key)
        assert label in lines and "n/a" not in lines[label], key
        if kind == "time":
            assert lines[label].rstrip(" |").endswith("x)"), key
    assert "| C warm step converged | 4/4 |" in table
    # the latency tail: a 300-step random walk, C (wall and CPU clock) and model.solve, and the costs
    tail = table.split("## Latency tail", 1)[1]
    for runner in ("C warm step, default, wall", "C warm step, default, cpu", "model.solve warm (Python)"):
        row = [line for line in tail.splitlines() if line.startswith(f"| Table 2 | Cosserat, 4 steps | {runner} |")]
        assert len(row) == 1 and "| 300/300 |" in row[0], runner
    # the machine's floor: one residual per call, timed per call on both clocks
    for clock in ("wall", "cpu"):
        (row,) = [line for line in tail.splitlines()
                  if line.startswith(f"| Table 2 | Cosserat, 4 steps | C one residual, fixed work (floor), {clock} |")]
        p50 = float(row.split("|")[5])
        assert p50 > 0 and "| n/a |" in row  # the floor has no convergence or stages to report
    assert any(line.startswith("| Cosserat, 4 steps | ") for line in tail.splitlines())
