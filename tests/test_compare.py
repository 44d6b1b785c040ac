"""geomark.compare and ``geomark compare``: segmenters side by side on shared stages."""

from __future__ import annotations

import csv
import shutil

import numpy as np
import pytest
from generic import SAMPLES, run_cli, run_main
from sklearn.cluster import KMeans

import geomark.cluster
from geomark import pipeline
from geomark.cluster import SOM1D
from geomark.compare import PREPROCESS_SEED, compare_segmenters
from geomark.errors import InputError
from geomark.evaluate import marker_errors
from geomark.io import read_landmarks, read_scan
from geomark.markers import MARKER_NAMES
from geomark.truth import truth_markers

STEMS = ("subject_001", "subject_003")
SEEDS = (0, 1)
OUTSIDE = np.array([2.0, 2.0])  # normalised height 2: twice the stature, off the body


class FixedSOM:
    """A deterministic segmenter: a SOM of fixed seed that ``segment`` cannot reseed.

    It has no ``get_params``, so :func:`geomark.pipeline.segment` fits it as it is.
    """

    def __init__(self, n_centres, seen):
        self.n_centres, self.seen = n_centres, seen

    def fit(self, points):
        self.seen.append(points.copy())
        self.nodes_ = SOM1D(n_nodes=self.n_centres, random_state=0).fit(points).nodes_
        self.links_ = np.column_stack([np.arange(self.n_centres - 1), np.arange(1, self.n_centres)])
        return self


class OutsidePoint:
    """Every centre at one point above the head."""

    def __init__(self, n_centres):
        self.n_centres = n_centres

    def fit(self, points):
        self.cluster_centers_ = np.tile(OUTSIDE, (self.n_centres, 1))
        return self


class Broken:
    def fit(self, points):
        raise ValueError("no centres today")


def recording_kmeans(seen):
    """A KMeans class (seeded by ``segment`` like any scikit-learn one) that records its input."""

    class RecordingKMeans(KMeans):
        def fit(self, X, y=None, sample_weight=None):
            seen.append(np.array(X, copy=True))
            return super().fit(X, y, sample_weight)

    return RecordingKMeans


def registry(seen):
    kmeans = recording_kmeans(seen.setdefault("kmeans", []))
    return {
        "fixed": lambda n_centres=22: FixedSOM(n_centres, seen.setdefault("fixed", [])),
        "kmeans": lambda n_centres=22: kmeans(n_clusters=n_centres, n_init=1, max_iter=50),
        "outside": lambda n_centres=22: OutsidePoint(n_centres),
        "broken": lambda n_centres=22: Broken(),
    }


@pytest.fixture(scope="module")
def scans(tmp_path_factory):
    """Two sample scans, every sixth point (fast), as .npy files with their .lnd beside them."""
    folder = tmp_path_factory.mktemp("scans")
    for stem in STEMS:
        np.save(folder / f"{stem}.npy", read_scan(SAMPLES / f"{stem}.ply").points[::6])
        shutil.copy(SAMPLES / f"{stem}.lnd", folder)
    return folder


@pytest.fixture(scope="module")
def compared(scans):
    seen = {}
    result = compare_segmenters(
        [scans / f"{stem}.npy" for stem in STEMS], segmenters=registry(seen), seeds=SEEDS
    )
    return result, seen


def test_every_segmenter_is_fitted_on_the_one_projection_of_its_scan(compared):
    result, seen = compared
    runs = len(SEEDS)
    assert len(seen["fixed"]) == len(seen["kmeans"]) == runs * len(STEMS)
    for i in range(len(STEMS)):
        on_scan = slice(i * runs, (i + 1) * runs)
        fitted = seen["fixed"][on_scan] + seen["kmeans"][on_scan]
        assert all(np.array_equal(points, fitted[0]) for points in fitted[1:])
        # what was fitted is the scan's projection (the figure keeps a thinned copy)
        preview = result.scans[i].points2d
        step = max(1, len(fitted[0]) // len(preview))
        assert np.array_equal(fitted[0][::step][: len(preview)], preview)
    assert not np.array_equal(seen["fixed"][0][:100], seen["fixed"][runs][:100])


def test_centres_at_a_point_off_the_body_are_all_outside(compared):
    result, _ = compared
    for scan in result.scans:
        outside = scan.results["outside"]
        assert outside.outside_share == 1.0
        assert outside.n_centres == 22
        assert all(run.outside.all() and run.outside.shape == (22,) for run in outside.runs)
    by_name = {row["segmenter"]: row for row in result.summary()}
    assert by_name["outside"]["outside_mean"] == 1.0
    # every centre of a SOM fitted inside lies in or near the body
    assert by_name["fixed"]["outside_mean"] < 0.2


def test_spread_is_zero_for_a_deterministic_segmenter_and_not_for_a_seeded_one(compared):
    result, _ = compared
    for scan in result.scans:
        fixed, kmeans = scan.results["fixed"], scan.results["kmeans"]
        assert len(fixed.labelled) == len(kmeans.labelled) == len(SEEDS)
        assert np.all(fixed.marker_spread < 1e-9)
        points = np.array([run.markers.to_array() for run in kmeans.labelled])
        by_hand = np.sqrt(np.mean(np.sum((points - points.mean(axis=0)) ** 2, axis=2), axis=0))
        np.testing.assert_allclose(kmeans.marker_spread, by_hand)
        assert kmeans.spread > 0.5
        assert not np.array_equal(kmeans.runs[0].centres, kmeans.runs[1].centres)


def test_errors_are_those_of_the_stages_run_by_hand_against_the_landmark_truth(compared, scans):
    result, _ = compared
    for scan_result, stem in zip(result.scans, STEMS):
        truth = truth_markers(read_landmarks(SAMPLES / f"{stem}.lnd"))
        # the deterministic segmenter's markers, from the stages run here
        prepared = pipeline.preprocess(read_scan(scans / f"{stem}.npy"), rng=PREPROCESS_SEED)
        projection = pipeline.project(prepared)
        outline = pipeline.hull(projection.points2d)
        seg = pipeline.segment(projection.points2d, FixedSOM(22, []), outline, rng=0)
        labelling = pipeline.label(seg, pipeline.skeleton(outline), outline, "thesis")
        lifted = pipeline.lift(labelling.to_array(), projection, outline)
        markers = pipeline.marker_set(prepared, [pipeline.Run(seg, labelling)], lifted, method="x")
        expected = marker_errors(markers, truth)
        fixed = scan_result.results["fixed"]
        for run in fixed.runs:
            np.testing.assert_allclose(run.errors, expected)
        np.testing.assert_allclose(fixed.marker_errors, expected)
        assert fixed.error == pytest.approx(expected.mean())
        # a seeded segmenter: its errors are the mean over seeds of each run's own
        kmeans = scan_result.results["kmeans"]
        per_run = np.array([marker_errors(run.markers, truth) for run in kmeans.runs])
        np.testing.assert_allclose(kmeans.marker_errors, per_run.mean(axis=0))
        assert np.isfinite(per_run).all() and per_run.mean() < 400


def test_a_failing_segmenter_is_recorded_and_the_others_go_on(compared):
    result, _ = compared
    by_name = {row["segmenter"]: row for row in result.summary()}
    assert by_name["broken"]["scans"] == 0
    assert by_name["broken"]["failed_runs"] == f"{len(SEEDS) * len(STEMS)}/{len(SEEDS) * 2}"
    assert np.isnan(by_name["broken"]["error_mean"])
    assert result.scans[0].results["broken"].failures == ["ValueError: no centres today"]
    assert by_name["fixed"]["scans"] == len(STEMS) and by_name["fixed"]["failed_runs"] == "0/4"
    errors = [scan.results["fixed"].error for scan in result.scans]
    assert by_name["fixed"]["error_mean"] == pytest.approx(np.mean(errors))
    assert by_name["fixed"]["error_median"] == pytest.approx(np.median(errors))


def test_rows_markdown_and_csv_hold_every_scan_and_segmenter(compared, tmp_path):
    result, _ = compared
    rows = result.rows()
    assert [(r["scan"], r["segmenter"]) for r in rows] == [
        (stem, name) for stem in STEMS for name in ("fixed", "kmeans", "outside", "broken")
    ]
    text = result.to_markdown()
    for name in result.names:
        assert f"| {name} |" in text
    assert "broken: ValueError: no centres today" in text
    result.write_csv(tmp_path / "t.csv")
    with open(tmp_path / "t.csv", newline="") as handle:
        written = list(csv.DictReader(handle))
    assert len(written) == len(rows)
    assert {f"error_{m}" for m in MARKER_NAMES} <= set(written[0])
    assert float(written[0]["error_mm"]) == pytest.approx(rows[0]["error_mm"], abs=1e-3)
    assert written[3]["error_mm"] == ""  # broken: no error


def test_the_figure_has_a_panel_per_segmenter_with_outside_centres_as_crosses(compared):
    from geomark.viz import plot_segmenter_comparison

    result, _ = compared
    fig = plot_segmenter_comparison(result.scans[0])
    assert [ax.get_title().splitlines()[0] for ax in fig.axes] == list(result.names)
    outside_panel = fig.axes[result.names.index("outside")]
    crosses = [line for line in outside_panel.lines if line.get_marker() == "x"]
    assert len(crosses) == 1
    np.testing.assert_array_equal(crosses[0].get_xydata(), np.tile(OUTSIDE[::-1], (22, 1)))
    assert "22 centres, 22 outside" in outside_panel.get_title()
    assert "ValueError" in fig.axes[result.names.index("broken")].get_title()


@pytest.mark.parametrize(
    ("kwargs", "phrase"),
    [
        ({"names": ["fixed", "nope"]}, "got nope"),
        ({"names": []}, "at least one segmenter"),
        ({"seeds": []}, "seeds"),
        ({"seeds": [0, 0]}, "distinct"),
        ({"n_centres": 0}, "n_centres"),
        ({"rules": "loose"}, "rules"),
        ({"truth": "/no/such/folder"}, "folder of .lnd"),
    ],
)
def test_bad_arguments_raise_one_line_input_errors(kwargs, phrase, scans):
    with pytest.raises(InputError, match=phrase) as info:
        compare_segmenters([scans], segmenters=registry({}), **kwargs)
    assert "\n" not in str(info.value)


def test_bad_scans_raise_before_any_work(scans, tmp_path):
    for given, phrase in [
        ([], "at least one scan"),
        ([tmp_path / "missing.ply"], "no such file"),
        ([tmp_path], "expected scans"),
        ([scans, scans / "subject_001.npy"], "distinct names"),
    ]:
        with pytest.raises(InputError, match=phrase):
            compare_segmenters(given, segmenters=registry({}))


@pytest.fixture
def cli_registry(monkeypatch):
    """The CLI's default registry, replaced by the fast test segmenters."""
    monkeypatch.setattr(geomark.cluster, "SEGMENTERS", registry({}), raising=False)


def test_cli_prints_the_table_and_writes_csv_markdown_and_a_figure_per_scan(
    cli_registry, capfd, scans, tmp_path
):
    out = tmp_path / "report"
    argv = ["compare", scans, "--segmenters", "fixed,outside", "--seeds", "2", "--out", out]
    code, printed, err = run_main(capfd, argv)
    assert code == 0, err
    assert "| fixed |" in printed and "| outside |" in printed and "| kmeans |" not in printed
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["table.csv", "table.md", *(f"{stem}.png" for stem in STEMS)]
    )
    assert (out / "table.md").read_text().strip() in printed
    with open(out / "table.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["scan"], r["segmenter"], r["runs"]) for r in rows] == [
        (stem, name, "2") for stem in STEMS for name in ("fixed", "outside")
    ]
    assert all(float(r["outside_share"]) == 1.0 for r in rows if r["segmenter"] == "outside")
    assert (out / f"{STEMS[0]}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("argv", "phrase"),
    [
        (["--segmenters", "fixed,kmeanz"], "got kmeanz"),
        (["--segmenters", ","], "comma-separated"),
        (["--truth", "/no/such/folder"], "folder of .lnd"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(cli_registry, capfd, scans, tmp_path, argv, phrase):
    out = tmp_path / "report"
    code, printed, err = run_main(capfd, ["compare", scans, *argv, "--out", out])
    assert code == 2 and printed == ""
    assert err.count("\n") == 1 and err.startswith("geomark: error: ") and phrase in err
    assert not out.exists()


def test_cli_without_scans_exits_2_with_one_line(cli_registry, capfd):
    code, printed, err = run_main(capfd, ["compare", "--segmenters", "fixed"])
    assert code == 2 and printed == ""
    assert err.strip() == "geomark: error: expected at least one scan, got none"


def test_the_console_command_runs_the_registered_segmenters(scans, tmp_path):
    out = tmp_path / "report"
    scan = scans / f"{STEMS[0]}.npy"
    proc = run_cli("compare", scan, "--segmenters", "som,lr", "--seeds", "2", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "| som | 1 | 0/2 |" in proc.stdout and "| lr | 1 |" in proc.stdout
    assert {p.name for p in out.iterdir()} == {"table.csv", "table.md", f"{STEMS[0]}.png"}
    proc = run_cli("compare", scan, "--segmenters", "som,kmeanz")
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == [
        "geomark: error: expected segmenters from som, kmeans, lle, lr, forel, got kmeanz"
    ]
