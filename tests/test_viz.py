"""Figures of the pipeline's stages (geomark.viz)."""

import numpy as np
import pytest

from geomark.estimate import estimate_markers
from geomark.synth.procedural import make_body
from geomark.viz import PANELS, plot_stages


@pytest.fixture(scope="module")
def stages_and_truth():
    body = make_body(20_000, rng=2, missing=("right_forearm",))
    _, stages = estimate_markers(body.points, rng=0, return_stages=True, method="skeleton")
    return stages, body.truth


def test_plot_stages_draws_the_thesis_panels(stages_and_truth, tmp_path):
    stages, truth = stages_and_truth
    path = tmp_path / "stages.png"
    fig = plot_stages(stages, truth=truth, path=path)
    assert [ax.get_title() for ax in fig.axes] == list(PANELS)
    assert "error vs truth: mean" in fig.get_suptitle()
    assert fig.get_suptitle().startswith("skeleton ")
    assert path.stat().st_size > 10_000
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    markers_ax = fig.axes[-1]
    labels = [t.get_text() for t in markers_ax.texts]
    assert "left wrist" in labels and "head" in labels
    legend = [t.get_text() for t in markers_ax.get_legend().get_texts()]
    # a missing forearm gives inferred markers, and the truth is drawn too
    assert {"estimated", "inferred", "truth"} <= set(legend)
    # the truth lands near the estimate in the normalised plane
    truth_line = next(line for line in markers_ax.lines if line.get_label() == "truth")
    drawn = np.column_stack([truth_line.get_ydata(), truth_line.get_xdata()])
    assert np.median(np.linalg.norm(drawn - stages.markers2d, axis=1)) < 0.05


def test_plot_stages_without_truth_or_path(stages_and_truth):
    stages, _ = stages_and_truth
    fig = plot_stages(stages)
    legend = [t.get_text() for t in fig.axes[-1].get_legend().get_texts()]
    assert "truth" not in legend
    pruning_ax = fig.axes[2]
    assert {"kept", "pruned"} <= {t.get_text() for t in pruning_ax.get_legend().get_texts()}


def test_report_figures_have_a_panel_per_marker_and_the_sigma_lines(tmp_path):
    from geomark.stats import sigma_bounds
    from geomark.viz import plot_error_histograms, plot_mahalanobis

    rng = np.random.default_rng(0)
    errors = rng.gamma(2.0, 8.0, size=(40, 13))
    fig = plot_error_histograms(errors, title="t", path=tmp_path / "e.png")
    shown = [ax for ax in fig.axes if ax.axison]
    assert len(shown) == 13 and shown[0].get_title().startswith("head: mean")
    assert (tmp_path / "e.png").read_bytes()[:4] == b"\x89PNG"
    fig = plot_mahalanobis(rng.chisquare(3, size=(40, 13)) ** 0.5, path=tmp_path / "m.png")
    lines = sorted(line.get_xdata()[0] for line in fig.axes[0].get_lines())
    np.testing.assert_allclose(lines, sigma_bounds(3))


def test_plot_stages_draws_the_3d_methods_own_stages(tmp_path):
    body = make_body(20_000, rng=2)
    markers, stages = estimate_markers(body.points, rng=0, return_stages=True)
    path = tmp_path / "solid.png"
    fig = plot_stages(stages, truth=body.truth, path=path)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles == ["parts, front", "parts, side", "markers, front", "markers, side"]
    assert fig.get_suptitle().startswith("geomark ") and "error vs truth" in fig.get_suptitle()
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert {"left leg", "right leg", "legs meet", "neck"} <= set(legend)
    # the markers drawn are the estimate's, in the prepared frame
    drawn = next(line for line in fig.axes[2].lines if line.get_label() == "estimated")
    np.testing.assert_allclose(drawn.get_xdata(), stages.points[:, 0])
    np.testing.assert_allclose(drawn.get_ydata(), stages.points[:, 2])
    # the arms' centre lines drawn are those their joints were read from
    from geomark.solid.joints import arm_line

    black = [line for line in fig.axes[0].lines if line.get_color() == "k"]
    for side in (1, -1):
        arm = arm_line(stages.parts, side, stages.prepared.points)
        assert arm is not None
        assert any(
            len(line.get_xdata()) == len(arm.line)
            and np.allclose(line.get_xdata(), arm.line[:, 0])
            and np.allclose(line.get_ydata(), arm.line[:, 2])
            for line in black
        )


def test_the_3d_stages_show_the_crotch_the_hips_read():
    from generic import SAMPLES

    from geomark.io import read_scan
    from geomark.solid.joints import crotch_height

    scan = read_scan(SAMPLES / "subject_000.ply")
    _, stages = estimate_markers(scan, rng=0, return_stages=True)
    crotch = crotch_height(stages.parts, stages.prepared.points)
    assert crotch is not None  # the sample's thighs are apart
    fig = plot_stages(stages)
    for ax in fig.axes[:2]:
        drawn = [line.get_ydata()[0] for line in ax.lines if line.get_label() == "crotch (hips)"]
        assert drawn == [pytest.approx(crotch)]
        legs_meet = [line for line in ax.lines if line.get_label() == "legs meet"]
        assert legs_meet[0].get_ydata()[0] == pytest.approx(stages.parts.crotch)


def test_the_3d_stages_show_the_trunks_axis_the_shoulders_are_read_upright_from():
    from generic import SAMPLES

    from geomark.io import read_scan
    from geomark.solid.joints import trunk_lean

    scan = read_scan(SAMPLES / "subject_000.ply")
    _, stages = estimate_markers(scan, rng=0, return_stages=True)
    lean, pelvis = trunk_lean(stages.parts)
    fig = plot_stages(stages)
    front, side = fig.axes[:2]
    axis = [line for line in front.lines if line.get_label().startswith("trunk axis")]
    assert len(axis) == 1 and f"{np.degrees(lean):+.1f}" in axis[0].get_label()
    x, z = axis[0].get_xdata(), axis[0].get_ydata()
    # from the pelvis' middle up to the neck, at the lean's angle
    np.testing.assert_allclose([x[0], z[0], z[1]], [pelvis[0], pelvis[1], stages.parts.neck])
    assert np.arctan2(x[1] - x[0], z[1] - z[0]) == pytest.approx(lean)
    assert not [line for line in side.lines if line.get_label().startswith("trunk axis")]


def test_calibration_figure_keeps_each_legend_inside_its_panel(tmp_path):
    from geomark.viz import plot_calibration

    levels = np.array([0.1, 0.5, 0.68, 0.9])
    labels = [
        "geomark: stature",
        "geomark: stature + flags + view + enclosure",
        "geomark: stature + flags + view + enclosure + atypicality",
    ]
    observed = {label: levels - 0.02 * i for i, label in enumerate(labels)}
    groups = {label: {"unflagged": 0.7, "flagged": 0.6, "open": 0.65} for label in labels}
    factors = np.array([0.5, 1.0, 2.0])
    path = tmp_path / "calibration.png"
    fig = plot_calibration(
        levels, observed, factors=factors, within={"geomark": [0.2, 0.68, 0.95]},
        reference=[0.17, 0.68, 0.99], by_group=groups, path=path,
    )  # fmt: skip
    assert path.stat().st_size > 0
    axes = fig.axes
    assert len(axes) == 3
    fig.draw_without_rendering()  # lays the figure out as savefig did
    for ax in axes:
        box, panel = ax.get_legend().get_window_extent(), ax.get_window_extent()
        # three long labels fit the bars' panel, above its bars, not over the next panel
        assert panel.x0 - 1 <= box.x0 and box.x1 <= panel.x1 + 1
    bars = axes[2]
    assert len(bars.patches) == 3 * 3
