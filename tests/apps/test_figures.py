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


# --- what a reader sees: artists, not bytes ----------------------------------------------------
def _texts(fig):
    """(axes index or -1 for the figure, window extent) of every visible, non-empty text drawn."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    found = []
    for k, ax in enumerate(fig.axes):
        texts = [ax.title, ax.xaxis.label, ax.yaxis.label]
        texts += [getattr(ax, "zaxis").label] if hasattr(ax, "zaxis") else []
        # 3-D tick labels are placed only at draw time of the projected box (their stored
        # extents are stale): on 3-D axes the axis labels and the title are checked
        for axis in () if hasattr(ax, "zaxis") else (ax.xaxis, ax.yaxis):
            low, high = sorted(axis.get_view_interval())
            span = (high - low) * 1e-9
            # matplotlib keeps labels of ticks outside the view (never drawn): leave them out
            texts += [t for t, loc in zip(axis.get_majorticklabels(), axis.get_majorticklocs())
                      if t.get_visible() and low - span <= loc <= high + span]
        found += [(k, t.get_window_extent(renderer)) for t in texts if t.get_text() and t.get_visible()]
    if fig._suptitle is not None:
        found.append((-1, fig._suptitle.get_window_extent(renderer)))
    return found


def _overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def assert_no_text_overlap_between_axes_and_nothing_clipped(fig):
    texts = _texts(fig)
    width, height = fig.bbox.width, fig.bbox.height
    for k, box in texts:
        assert box.x0 >= -1 and box.y0 >= -1 and box.x1 <= width + 1 and box.y1 <= height + 1, (k, box)
    for i, (k1, a) in enumerate(texts):
        for k2, b in texts[i + 1:]:
            if k1 != k2:
                assert not _overlaps(a, b), (k1, k2, a, b)


def test_the_reference_is_drawn_dashed_on_top_of_the_models(solutions, table5):
    reference, loaded, unloaded = solutions
    fig = figures.plot_backbones([loaded, unloaded], robot=table5, reference=reference)
    lines = fig.axes[0].get_lines()
    black = [line for line in lines if line.get_color() == "black"]
    others = [line for line in lines if line.get_color() != "black"]
    assert black and others
    assert all(line.get_linestyle() == "--" for line in black)
    assert min(line.get_zorder() for line in black) > max(line.get_zorder() for line in others)


def test_three_views_have_one_legend_below_and_no_overlapping_text(solutions, table5):
    reference, loaded, unloaded = solutions
    fig = figures.plot_backbone_views([loaded, unloaded], robot=table5, reference=reference,
                                      title="Table 5 robot under a tip force of 0.05 N along y, three views of it")
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in fig.axes)
    assert_no_text_overlap_between_axes_and_nothing_clipped(fig)


def test_path_statistics_have_integer_ticks_where_counts_are_plotted(path_result):
    fig = figures.plot_path_statistics(path_result)
    fig.canvas.draw()
    iterations_axis, *_, step_axis = fig.axes
    for ticks in (iterations_axis.get_yticks(), step_axis.get_xticks()):
        assert np.all(ticks == np.round(ticks)), ticks
    assert_no_text_overlap_between_axes_and_nothing_clipped(fig)


def test_path_overview_has_no_overlapping_text(path_result, table5):
    assert_no_text_overlap_between_axes_and_nothing_clipped(figures.plot_path_overview(path_result, table5))


def test_backbones_are_drawn_smooth_inside_each_arc(table5):
    """A PCS backbone is the exact arcs of its pieces, not their chords: points between the
    corners lie on the arcs (checked against a model whose corners are those points)."""
    actuation = cc.Actuation((0.4, 0.4), (0.195, 0.115))
    coarse = cc.PCSModel(table5, pieces_per_section=2, samples_per_piece=6, point_force_slots=2).solve(actuation)
    fine = cc.PCSModel(table5, pieces_per_section=12, samples_per_piece=1, point_force_slots=0).solve(actuation)
    assert len(coarse.corners) < len(coarse.backbone)
    np.testing.assert_allclose(coarse.arc_length, fine.arc_length, atol=1e-15)
    np.testing.assert_allclose(coarse.backbone, fine.backbone, atol=1e-12)
    assert np.all(np.diff(coarse.arc_length) > 0)  # no zero-length sections from the unused slots


def test_point_cloud_is_coloured_by_the_quantity_with_one_colour_bar(tmp_path):
    rng = np.random.default_rng(3)
    points = rng.normal(size=(500, 3)) * 0.01
    values = points[:, 2] * 1e3  # depth in mm
    fig = figures.plot_point_cloud(points, values, "depth [mm]", title="cloud")
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 3 and len(fig.axes) == 4  # three projections, one shared colour bar
    for ax in panels:
        cloud = ax.collections[0]
        drawn = cloud.get_array()
        assert len(drawn) == 500 and np.all(np.diff(drawn) >= 0)  # largest values drawn last, on top
        assert cloud.get_clim() == (values.min(), values.max())
    assert fig.axes[3].get_ylabel() == "depth [mm]"
    assert_png(figures.save_figure(fig, tmp_path / "cloud.png"))


@pytest.mark.parametrize("points, values, field", [
    (np.zeros((4, 2)), np.zeros(4), "points"),
    (np.zeros((4, 3)), np.zeros(3), "values"),
    (np.full((4, 3), np.nan), np.zeros(4), "finite"),
])
def test_point_cloud_rejects_bad_inputs(points, values, field):
    with pytest.raises(ValueError, match=field):
        figures.plot_point_cloud(points, values, "v")
