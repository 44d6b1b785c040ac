"""The interactive 3-D view (geomark.viz.show3d) and its standalone offline HTML file."""

import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

import geomark as gm
from geomark.errors import InputError
from geomark.markers import MARKER_NAMES, MarkerSet
from geomark.synth.procedural import make_body
from geomark.viz import show3d, write_html

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data_samples" / "subject_000"
#: Debian's chromium package; scripts/setup.sh installs it when run as root.
CHROMIUM = "/usr/bin/chromium"
#: Flags a root, offline, GPU-less machine needs (a fresh profile is added per run).
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


@pytest.fixture(scope="module")
def body_and_estimate():
    body = make_body(20_000, rng=3)
    return body, gm.estimate_markers(body.points, rng=0)


def _trace(fig, name):
    (trace,) = [t for t in fig.data if t.name == name]
    return trace


def _xyz(trace):
    return np.column_stack([np.asarray(axis, dtype=float) for axis in (trace.x, trace.y, trace.z)])


def test_show3d_draws_a_subset_of_the_scan_the_markers_and_the_truth(body_and_estimate):
    body, markers = body_and_estimate
    fig = show3d(body.points, markers, body.truth, max_points=2_000, rng=1)
    assert [t.name for t in fig.data] == ["scan", "markers", "truth", "error"]
    shown = _xyz(_trace(fig, "scan"))
    assert shown.shape == (2_000, 3)
    # every drawn point is a distinct point of the scan
    rows = {tuple(p) for p in body.points}
    assert all(tuple(p) in rows for p in shown)
    assert len({tuple(p) for p in shown}) == 2_000
    labels = [name.replace("_", " ") for name in MARKER_NAMES]
    for name, expected in (("markers", markers), ("truth", body.truth)):
        trace = _trace(fig, name)
        assert list(trace.text) == labels
        np.testing.assert_allclose(_xyz(trace), expected.to_array())


def test_show3d_error_lines_join_each_truth_marker_to_its_estimate(body_and_estimate):
    body, markers = body_and_estimate
    fig = show3d(body.points, markers, body.truth, max_points=100)
    error = _trace(fig, "error")
    xyz = _xyz(error).reshape(len(MARKER_NAMES), 3, 3)
    np.testing.assert_allclose(xyz[:, 0], body.truth.to_array())
    np.testing.assert_allclose(xyz[:, 1], markers.to_array())
    assert np.isnan(xyz[:, 2]).all()  # the gap between two markers' lines
    distances = np.linalg.norm(markers.to_array() - body.truth.to_array(), axis=1)
    hovered = [float(re.search(r": ([\d.]+) mm", t).group(1)) for t in error.text[::3]]
    np.testing.assert_allclose(hovered, distances, atol=0.051)
    assert f"mean {distances.mean():.1f} mm" in fig.layout.title.text


def test_show3d_converts_a_truth_in_metres_to_the_markers_units(body_and_estimate):
    body, markers = body_and_estimate
    truth_m = MarkerSet.from_array(body.truth.to_array() / 1000.0, units="m")
    fig = show3d(body.points, markers, truth_m, max_points=100)
    np.testing.assert_allclose(_xyz(_trace(fig, "truth")), body.truth.to_array())


def test_show3d_keeps_every_point_of_a_small_scan_and_is_seeded():
    points = np.random.default_rng(0).normal(size=(300, 3))
    fig = show3d(points)
    assert [t.name for t in fig.data] == ["scan"]
    np.testing.assert_array_equal(_xyz(fig.data[0]), points)
    big = np.random.default_rng(1).normal(size=(5_000, 3))
    first, again, other = (_xyz(show3d(big, max_points=50, rng=r).data[0]) for r in (4, 4, 5))
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


@pytest.mark.parametrize(
    ("scan", "options", "message"),
    [
        (np.zeros(120), {}, "expected scan points as an (n, 3) array, got shape (120,)"),
        (np.zeros((10, 3)), {"max_points": 0}, "expected max_points as a positive integer"),
        (np.zeros((10, 3)), {"max_points": True}, "expected max_points as a positive integer"),
    ],
)
def test_show3d_refuses_bad_input_in_one_line(scan, options, message):
    with pytest.raises(InputError, match=re.escape(message)) as caught:
        show3d(scan, **options)
    assert "\n" not in str(caught.value)


def test_write_html_embeds_plotly_and_writes_atomically(tmp_path):
    fig = show3d(np.random.default_rng(0).normal(size=(50, 3)))
    path = write_html(fig, tmp_path / "view.html")
    html = path.read_text(encoding="utf-8")
    # plotly.js itself is in the file: no script is loaded from anywhere
    assert re.search(r"<script[^>]*\ssrc=", html) is None
    assert "Plotly.newPlot" in html and len(html) > 1_000_000
    assert sorted(p.name for p in tmp_path.iterdir()) == ["view.html"]
    with pytest.raises(InputError, match=r"expected .*\.html"):
        write_html(fig, tmp_path / "view.png")
    with pytest.raises(InputError, match="HTML view"):
        write_html(fig, tmp_path / "missing" / "view.html")


def test_show3d_path_writes_the_same_view(tmp_path):
    points = np.random.default_rng(0).normal(size=(50, 3))
    show3d(points, path=tmp_path / "view.html", title="a title for the test")
    assert "a title for the test" in (tmp_path / "view.html").read_text(encoding="utf-8")


def test_html_view_renders_offline_in_headless_chromium(tmp_path):
    if shutil.which(CHROMIUM) is None:
        pytest.fail(
            f"expected Debian's chromium at {CHROMIUM} for the browser test, got none: "
            "run scripts/setup.sh as root or `apt-get install -y chromium`"
        )
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.fail("expected playwright for the browser test: pip install 'geomark[notebooks]'")
    scan = gm.read_scan(f"{SAMPLE}.ply")
    markers = gm.estimate_markers(scan, rng=0)
    truth = gm.truth_markers(gm.read_landmarks(f"{SAMPLE}.lnd"))
    path = write_html(show3d(scan, markers, truth, max_points=5_000), tmp_path / "view.html")
    problems, requests = [], []
    with sync_playwright() as playwright, tempfile.TemporaryDirectory() as profile:
        browser = playwright.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS
        )
        try:
            page = browser.new_page()
            page.on("console", lambda m: m.type == "error" and problems.append(m.text))
            page.on("pageerror", lambda e: problems.append(str(e)))
            page.on("request", lambda r: requests.append(r.url))
            page.goto(path.as_uri())
            page.wait_for_function(
                "() => document.getElementById('geomark-view')?._fullLayout !== undefined",
                timeout=30_000,
            )
            drawn = page.evaluate(
                """() => document.getElementById('geomark-view')._fullData.map(
                       t => ({name: t.name, n: t.x.length, text: Array.from(t.text || [])}))"""
            )
            has_canvas = page.evaluate("() => document.querySelector('canvas') !== null")
        finally:
            browser.close()
    assert problems == []
    # nothing but the file itself was fetched: the view works offline
    assert requests == [path.as_uri()]
    assert has_canvas
    by_name = {trace["name"]: trace for trace in drawn}
    assert list(by_name) == ["scan", "markers", "truth", "error"]
    assert by_name["scan"]["n"] == 5_000
    labels = [name.replace("_", " ") for name in MARKER_NAMES]
    assert by_name["markers"]["text"] == labels and by_name["markers"]["n"] == 13
    assert by_name["truth"]["n"] == 13
    assert by_name["error"]["n"] == 3 * 13
