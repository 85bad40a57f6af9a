"""Rerun logging: write a solve and a 20-step path to .rrd files, read them back and compare with
the solutions."""

from collections import defaultdict

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr

import ctr_casadi as cc
from ctr_casadi.apps.rerun_logging import TUBE_COLORS, RerunLogger, RerunSink


def read_rrd(path):
    """{entity path: [row dicts]} of every chunk in the first recording of an .rrd file."""
    rows = defaultdict(list)
    for chunk in rr.chunk.RrdReader(str(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if n not in ("log_time", "rerun.controls.RowId")]
        # duration timelines (path_s) as integer nanoseconds: pyarrow cannot make timedeltas of them
        columns = {
            n: (batch.column(n).cast(pa.int64()) if pa.types.is_duration(batch.column(n).type) else batch.column(n)).to_pylist()
            for n in names
        }
        for r in range(batch.num_rows):
            rows[chunk.entity_path].append({n: columns[n][r] for n in names})
    return rows


def by_step(rows, component):
    """{step: value} of one component (rows without the step timeline are skipped)."""
    return {row["step"]: row[component] for row in rows if row.get("step") is not None and row.get(component) is not None}


@pytest.fixture(scope="module")
def loads():
    return cc.Loads(tip_forces={0: (0.0, 0.05, 0.0)}, point_forces=[(0.03, (0.02, 0.0, 0.0))], gravity=cc.DEFAULT_GRAVITY)


@pytest.fixture(scope="module")
def single(table5_cosserat, loads, tmp_path_factory):
    solution = table5_cosserat.solve(cc.Actuation((0.4, -0.2), (0.18, 0.11)), loads)
    assert solution.converged
    path = tmp_path_factory.mktemp("rrd") / "one.rrd"
    with RerunLogger(table5_cosserat.robot, RerunSink.save(path)) as logger:
        logger.log_solution(solution, stability_margin=table5_cosserat.stability_margin(solution))
    return solution, read_rrd(path), path


@pytest.fixture(scope="module")
def path_log(table5_cosserat, tmp_path_factory):
    actuations = cc.presets.table6_path(3, stride=6)
    assert len(actuations) == 20
    result = cc.follow_path(table5_cosserat, actuations)
    assert result.converged
    path = tmp_path_factory.mktemp("rrd") / "path.rrd"
    with RerunLogger(table5_cosserat.robot, RerunSink.save(path)) as logger:
        logger.log_path(result)
    return result, read_rrd(path), path


def test_single_solve_entities(single):
    _, rows, _ = single
    for entity in ("/robot/tube_0", "/robot/tube_1", "/robot/transitions", "/robot/tip",
                   "/robot/loads/tip_force_0", "/robot/loads/point_force_0", "/robot/loads/gravity",
                   "/stats/residual_norm", "/stats/iterations", "/stats/solve_time_s", "/stats/stability_margin",
                   "/tip/x", "/tip/y", "/tip/z", "/torsion/proximal/tube_0", "/torsion/distal/tube_1"):
        assert entity in rows, entity


def test_tube_strips_have_the_outer_radius_and_fixed_colours(single, table5):
    solution, rows, _ = single
    tips = solution.actuation.tip_arc_lengths(table5)
    for i, tube in enumerate(table5.tubes):
        (row,) = rows[f"/robot/tube_{i}"]
        assert row["LineStrips3D:radii"] == [pytest.approx(tube.outer_diameter / 2, rel=1e-7)]  # float32
        r, g, b = TUBE_COLORS[i]
        assert row["LineStrips3D:colors"] == [(r << 24) | (g << 16) | (b << 8) | 255]
        (strip,) = row["LineStrips3D:strips"]
        strip = np.array(strip)
        # the strip starts at the base plate and ends at the tube's own tip
        np.testing.assert_allclose(strip[0], [0, 0, 0], atol=1e-9)
        tip_i = [np.interp(tips[i], solution.arc_length, solution.backbone[:, j]) for j in range(3)]
        np.testing.assert_allclose(strip[-1], tip_i, rtol=1e-6, atol=1e-8)
    # the innermost tube's strip is the whole backbone
    assert len(rows["/robot/tube_0"][0]["LineStrips3D:strips"][0]) == len(solution.backbone)


def test_load_arrows_point_along_the_force_with_newton_labels(single):
    _, rows, _ = single
    (row,) = rows["/robot/loads/tip_force_0"]
    (vector,) = row["Arrows3D:vectors"]
    np.testing.assert_allclose(vector, [0.0, 0.05 * 0.1, 0.0], rtol=1e-6)  # 0.1 m per N
    assert row["Arrows3D:labels"] == ["0.05 N"]


def test_single_solve_tip_and_scalars_match_the_solution(single):
    solution, rows, _ = single
    tip_rows = [r for r in rows["/robot/tip"] if r.get("Transform3D:translation") is not None]
    np.testing.assert_allclose(tip_rows[0]["Transform3D:translation"][0], solution.tip_position, rtol=1e-6)  # float32
    for axis, value in zip("xyz", solution.tip_position):
        assert rows[f"/tip/{axis}"][0]["Scalars:scalars"] == [value]  # scalars are stored as float64
    assert rows["/stats/iterations"][0]["Scalars:scalars"] == [solution.iterations]


def test_path_has_20_steps_on_both_timelines(path_log):
    result, rows, _ = path_log
    steps = sorted(by_step(rows["/tip/x"], "Scalars:scalars"))
    assert steps == list(range(20))
    path_s = [row["path_s"] for row in rows["/tip/x"]]
    # path_s is a duration timeline: 1 s of timeline = 1 m of path
    np.testing.assert_allclose(np.array(path_s) * 1e-9, result.path_s, rtol=0, atol=1e-9)  # ns resolution


def test_path_tip_positions_equal_the_solutions(path_log):
    result, rows, _ = path_log
    logged = np.array([[by_step(rows[f"/tip/{axis}"], "Scalars:scalars")[k][0] for axis in "xyz"] for k in range(20)])
    np.testing.assert_array_equal(logged, result.tip_positions)
    frames = by_step(rows["/robot/tip"], "Transform3D:translation")
    np.testing.assert_allclose([frames[k][0] for k in range(20)], result.tip_positions, rtol=1e-6, atol=1e-9)
    trail = by_step(rows["/robot/tip_trajectory"], "LineStrips3D:strips")
    assert len(trail[19][0]) == 20


def test_path_scalars_match_the_steps(path_log):
    result, rows, _ = path_log
    margins = by_step(rows["/stats/stability_margin"], "Scalars:scalars")
    np.testing.assert_array_equal([margins[k][0] for k in range(20)], result.stability_margins)
    iterations = by_step(rows["/stats/iterations"], "Scalars:scalars")
    assert [iterations[k][0] for k in range(20)] == list(result.iterations)
    distal = by_step(rows["/torsion/distal/tube_1"], "Scalars:scalars")
    assert len(distal) == 20
    snaps = by_step(rows["/stats/snap"], "Scalars:scalars")
    assert [snaps[k][0] for k in range(20)] == [0.0] * 20


def test_recording_carries_the_default_blueprint(path_log):
    _, _, path = path_log
    reader = rr.chunk.RrdReader(str(path))
    assert len(reader.recordings()) == 1
    assert len(reader.blueprints()) == 1


def test_loggers_do_not_share_state(table5, table5_cosserat, tmp_path):
    solution = table5_cosserat.solve(cc.Actuation((0.0, 0.0), (0.195, 0.115)))
    first = RerunLogger(table5, RerunSink.save(tmp_path / "a.rrd"))
    second = RerunLogger(table5, RerunSink.save(tmp_path / "b.rrd"))
    first.log_solution(solution, step=0)
    first.close()
    second.close()
    assert "/robot/tube_0" in read_rrd(tmp_path / "a.rrd")
    assert "/robot/tube_0" not in read_rrd(tmp_path / "b.rrd")
    assert first.recording.get_recording_id() != second.recording.get_recording_id()


@pytest.mark.parametrize(
    "kwargs, field",
    [({"kind": "file"}, "kind"), ({"kind": "save"}, "path"), ({"kind": "serve", "grpc_port": 0}, "grpc_port")],
)
def test_bad_sinks(kwargs, field):
    with pytest.raises(ValueError, match=field):
        RerunSink(**kwargs)


def test_bad_logger_inputs(table5, table5_cosserat):
    with pytest.raises(ValueError, match="robot"):
        RerunLogger("table5")
    with pytest.raises(ValueError, match="force_scale"):
        RerunLogger(table5, force_scale=0.0)
    logger = RerunLogger(table5)
    with pytest.raises(ValueError, match="solution"):
        logger.log_solution("not a solution")
    solution = table5_cosserat.solve(cc.Actuation((0.0, 0.0), (0.195, 0.115)))
    with pytest.raises(ValueError, match="path_s"):
        logger.log_sequence([solution, solution], path_s=[0.0])


def _chunk_counts(path):
    """(effective, theoretical lower bound) chunk counts of a recording, as `rerun rrd stats`
    reports them (its optimization check)."""
    import re
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "stats", str(path)], capture_output=True, text=True,
                          timeout=120)
    text = done.stdout + done.stderr
    lower = re.search(r"theoretical lower bound:\s*(\d+)", text)
    effective = re.search(r"effective:\s*(\d+)", text)
    assert lower and effective, text[-2000:]
    return int(effective.group(1)), int(lower.group(1))


def test_a_path_recording_is_near_rerun_s_lower_bound_of_chunks(path_log):
    _, _, path = path_log
    effective, lower = _chunk_counts(path)
    assert effective <= 3 * lower, (effective, lower)


def test_streaming_in_blocks_sends_one_chunk_per_entity_and_block(table5, path_log, tmp_path):
    result, _, _ = path_log
    path = tmp_path / "blocks.rrd"
    with RerunLogger(table5, RerunSink.save(path), block_size=5) as logger:
        for step in result.steps:  # 20 steps, streamed live: 4 blocks
            logger.log_step(step)
    rows = read_rrd(path)
    assert sorted(by_step(rows["/tip/x"], "Scalars:scalars")) == list(range(20))
    chunks = sum(1 for chunk in rr.chunk.RrdReader(str(path)).stream().to_chunks()
                 if chunk.entity_path == "/tip/x")
    assert chunks == 4
