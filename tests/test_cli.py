import json

import numpy as np
import pytest
from generic import SAMPLES, constructed_landmarks, rotation_z, run_cli

from geomark import MARKER_NAMES
from geomark.io import write_landmarks, write_ply
from geomark.synth.procedural import make_body


def test_info_reports_units_and_orientation(tmp_path):
    points = make_body(30_000, rng=0).points @ rotation_z(90.0).T / 1000.0
    path = write_ply(tmp_path / "turned.ply", points)
    proc = run_cli("info", path, "--json", check=True)
    info = json.loads(proc.stdout)
    assert info["points"] == 30_000 and info["units"] == "m"
    np.testing.assert_allclose(info["up"], [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(info["left"], [0, 1, 0], atol=0.05)  # +x turned by 90°
    assert info["orientation_confidence"] > 0.5
    text = run_cli("info", path, check=True).stdout
    assert "units          m (detected)" in text and "30,000" in text


def test_truth_prints_and_writes_marker_json(tmp_path):
    landmarks, expected = constructed_landmarks()
    path = write_landmarks(tmp_path / "s.lnd", landmarks, subject_id="7")
    proc = run_cli("truth", path, "--out", tmp_path / "t.json", check=True)
    printed = json.loads(proc.stdout)
    assert printed == json.loads((tmp_path / "t.json").read_text())
    assert list(printed["markers"]) == list(MARKER_NAMES) and printed["method"] == "truth"
    np.testing.assert_allclose(printed["markers"]["left_hip"], expected["left_hip"], atol=1e-3)


def test_usage_errors_exit_non_zero():
    proc = run_cli("no-such-command")
    assert proc.returncode == 2 and "invalid choice" in proc.stderr


def test_estimate_prints_marker_json_writes_files_and_compares_with_truth(tmp_path):
    scan = SAMPLES / "subject_001.ply"
    proc = run_cli(
        "estimate",
        scan,
        "--truth",
        SAMPLES / "subject_001.lnd",
        "--out",
        tmp_path / "m.json",
        "--plot",
        tmp_path / "stages.png",
        check=True,
    )
    assert proc.stderr == ""  # no warnings, no library chatter on success
    printed = json.loads(proc.stdout)
    written = json.loads((tmp_path / "m.json").read_text())
    assert {"scan", "units", "method", "markers", "flags", "frame", "seconds"} <= set(printed)
    assert printed["markers"] == written["markers"] and printed["method"] == "geomark"
    assert printed["scan"] == "subject_001.ply" and printed["seconds"] > 0
    truth = json.loads((SAMPLES / "subject_001.json").read_text())["truth"]["markers"]
    for name in MARKER_NAMES:
        error = np.linalg.norm(np.subtract(printed["markers"][name], truth[name]))
        assert printed["errors_mm"][name] == pytest.approx(error, abs=0.06)
    assert (tmp_path / "stages.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_estimate_table_and_same_seed_same_markers(tmp_path):
    scan = SAMPLES / "subject_003.ply"
    table = run_cli(
        "estimate", scan, "--truth", SAMPLES / "subject_003.json", "--table", check=True
    )
    lines = table.stdout.splitlines()
    assert lines[0].startswith("subject_003.ply: geomark")
    assert [line.split()[0] for line in lines[2:15]] == list(MARKER_NAMES)
    assert lines[15].split()[0] == "mean" and float(lines[15].split()[1]) < 60.0
    # the calibrated 68 % radius beside each marker, then its error
    assert lines[1].split()[4:7] == ["r68", "mm", "error"]
    written = json.loads(run_cli("estimate", scan, check=True).stdout)
    assert float(lines[2].split()[4]) == pytest.approx(written["uncertainty"]["head"], abs=0.06)
    a = json.loads(run_cli("estimate", scan, "--rng", 5, check=True).stdout)
    b = json.loads(run_cli("estimate", scan, "--rng", 5, check=True).stdout)
    assert a["markers"] == b["markers"]


def test_estimate_of_a_turned_scan_in_metres_comes_back_in_its_frame(tmp_path):
    from geomark import read_scan

    points = read_scan(SAMPLES / "subject_005.ply").points
    turned = points @ rotation_z(120.0).T / 1000.0
    path = write_ply(tmp_path / "turned.ply", turned, dtype=np.float64)
    base = json.loads(run_cli("estimate", SAMPLES / "subject_005.ply", check=True).stdout)
    moved = json.loads(run_cli("estimate", path, check=True).stdout)
    assert moved["units"] == "m"
    for name in MARKER_NAMES:
        expected = rotation_z(120.0) @ np.array(base["markers"][name]) / 1000.0
        # the same body seen turned: markers agree to a few mm in the input frame
        assert np.linalg.norm(np.array(moved["markers"][name]) - expected) < 0.02, name


def test_synth_writes_its_subjects_quietly_off_a_terminal(tmp_path):
    out = tmp_path / "new" / "pop"
    proc = run_cli("synth", "--n", 1, "--out", out, "--seed", 3, check=True)
    assert (proc.stdout, proc.stderr) == (f"wrote 1 subjects to {out}\n", "")
    assert sorted(p.name for p in out.iterdir()) == [
        "synth_00000.json",
        "synth_00000.lnd",
        "synth_00000.ply",
    ]


@pytest.mark.parametrize("suffix", [".c3d", ".trc"])
def test_estimate_writes_motion_capture_files_and_an_html_view(tmp_path, suffix):
    proc = run_cli(
        "estimate", SAMPLES / "subject_003.ply", "--out", tmp_path / f"m{suffix}",
        "--html", tmp_path / "view.html", check=True,
    )  # fmt: skip
    printed = np.array([json.loads(proc.stdout)["markers"][name] for name in MARKER_NAMES])
    if suffix == ".c3d":
        import ezc3d

        c3d = ezc3d.c3d(str(tmp_path / "m.c3d"))
        labels = c3d["parameters"]["POINT"]["LABELS"]["value"]
        points = c3d["data"]["points"][:3, :, 0].T
        assert labels == list(MARKER_NAMES)
    else:
        import opensim

        table = opensim.TimeSeriesTableVec3(str(tmp_path / "m.trc"))
        labels = list(table.getColumnLabels())
        row = table.getRowAtIndex(0)
        points = np.array([[row[i][k] for k in range(3)] for i in range(len(labels))])
        assert labels == list(MARKER_NAMES)
    np.testing.assert_allclose(points, printed, atol=1e-3)
    html = (tmp_path / "view.html").read_text()
    assert "<script src=" not in html and "left knee" in html
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([f"m{suffix}", "view.html"])
