import json

import numpy as np
from bodies import make_body
from generic import constructed_landmarks, rotation_z, run_cli

from geomark import MARKER_NAMES
from geomark.io import write_landmarks, write_ply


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
