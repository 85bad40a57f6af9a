"""Figures render headless to non-empty PNGs, with equal axis scaling and honest tip-error marks."""

import numpy as np
import pytest

import ctr_casadi as cc
from ctr_casadi.apps import figures
from ctr_casadi.cli import main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def assert_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 5000  # a drawn figure, not an empty canvas


@pytest.fixture(scope="module")
def solutions(table5, table5_cosserat):
    fine = cc.CosseratModel(table5, steps_per_segment=40)
    actuation = cc.Actuation((0.3, 0.0), (0.195, 0.115))
    loads = cc.Loads(tip_forces={0: (0.0, 0.05, 0.0)})
    reference = fine.solve(actuation, loads)
    loaded = table5_cosserat.solve(actuation, loads)
    unloaded = table5_cosserat.solve(actuation)
    assert reference.converged and loaded.converged and unloaded.converged
    return reference, loaded, unloaded


@pytest.fixture(scope="module")
def path_result(table5_cosserat):
    result = cc.follow_path(table5_cosserat, cc.presets.table6_path(3, stride=8))
    assert result.converged
    return result


def test_backbones_3d_equal_axes_and_error_spheres(solutions, table5, tmp_path):
    reference, loaded, unloaded = solutions
    out = tmp_path / "backbones.png"
    fig = figures.plot_backbones([loaded, unloaded], out, robot=table5, labels=["coarse", "unloaded"],
                                 reference=reference, title="test")
    assert_png(out)
    ax = fig.axes[0]
    spans = [np.diff(ax.get_xlim())[0], np.diff(ax.get_ylim())[0], np.diff(ax.get_zlim())[0]]
    np.testing.assert_allclose(spans, spans[0], rtol=1e-12)
    labels = [text.get_text() for text in ax.get_legend().get_texts()]
    error_mm = np.linalg.norm(unloaded.tip_position - reference.tip_position) * 1e3
    expected = f"J_e = {100 * unloaded.tip_error(reference):.2f} % ({error_mm:.2f} mm)"
    assert expected in labels
    assert error_mm > 5  # the unloaded shape is far from the loaded reference: a visible sphere


def test_backbones_planar_projection_draws_circles(solutions, tmp_path):
    reference, loaded, unloaded = solutions
    out = tmp_path / "xz.png"
    fig = figures.plot_backbones([loaded, unloaded], out, reference=reference, projection="xz")
    assert_png(out)
    circles = fig.axes[0].patches
    assert len(circles) == 2
    error = np.linalg.norm(unloaded.tip_position - reference.tip_position) * 1e3
    assert circles[1].get_radius() == pytest.approx(error)


def test_single_solution_without_robot_or_path(solutions):
    fig = figures.plot_backbones(solutions[0])
    assert len(fig.axes) == 1


def test_tip_trajectory_and_statistics(path_result, table5, tmp_path):
    for name, fig in (
        ("trajectory.png", figures.plot_tip_trajectory(path_result, table5)),
        ("statistics.png", figures.plot_path_statistics(path_result)),
        ("overview.png", figures.plot_path_overview(path_result, table5, title="path 3")),
    ):
        figures.save_figure(fig, tmp_path / name)
        assert_png(tmp_path / name)
    stats = figures.plot_path_statistics(path_result)
    iterations_line = stats.axes[0].lines[0]
    np.testing.assert_array_equal(iterations_line.get_ydata(), path_result.iterations)


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda s: figures.plot_backbones([]), "solutions"),
        (lambda s: figures.plot_backbones(s[:2], projection="top"), "projection"),
        (lambda s: figures.plot_backbones(s[:2], labels=["one"]), "labels"),
        (lambda s: figures.plot_backbones(s[:1], "figure.jpg"), "figure path"),
        (lambda s: figures.plot_tip_trajectory(cc.PathResult()), "no steps"),
        (lambda s: figures.plot_path_statistics(cc.PathResult()), "no steps"),
    ],
)
def test_bad_figure_inputs(call, field, solutions):
    with pytest.raises(ValueError, match=field):
        call(list(solutions))


def test_cli_renders_one_of_each(tmp_path, capsys):
    backbone, overview = tmp_path / "solve.png", tmp_path / "path.png"
    assert main(["solve", "--robot", "table5", "--alpha", "0.3", "0", "--beta", "0.195", "0.115",
                 "--steps", "10", "--plot", str(backbone)]) == 0
    assert main(["path", "--preset", "table6-2", "--steps", "10", "--stride", "40", "--plot", str(overview)]) == 0
    capsys.readouterr()
    assert_png(backbone)  # the 3-D backbone figure
    assert_png(overview)  # tip trajectory + solver statistics
