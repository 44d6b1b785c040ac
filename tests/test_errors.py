"""Bad input: one clear line, a GeomarkError from the API, exit 2 from the CLI."""

import numpy as np
import pytest
from generic import constructed_landmarks, run_cli

from geomark import (
    GeomarkError,
    LandmarkError,
    NotAHumanScanError,
    ScanReadError,
    prepare_scan,
    read_landmarks,
    read_scan,
    truth_markers,
)
from geomark.io import write_landmarks, write_ply
from geomark.synth.procedural import make_body


def _truncated_ply(path):
    write_ply(path, make_body(5000, rng=0).points)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])


def _nan_ply(path):
    points = make_body(5000, rng=0).points.astype("<f4")
    points[10] = np.nan
    points[20, 1] = np.inf
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
    header += "property float x\nproperty float y\nproperty float z\nend_header\n"
    path.write_bytes(header.encode() + points.tobytes())


BAD_SCANS = {
    "missing": (lambda p: None, ScanReadError, "no such file"),
    "directory": (lambda p: p.mkdir(), ScanReadError, "a directory"),
    "empty": (lambda p: p.write_bytes(b""), ScanReadError, "empty file"),
    "garbage": (
        lambda p: p.write_bytes(np.random.default_rng(0).bytes(4000)),
        ScanReadError,
        "starting with 'ply'",
    ),
    "truncated": (_truncated_ply, ScanReadError, "truncated"),
    "nan": (_nan_ply, ScanReadError, "2 of 5000 rows with NaN or inf"),
}


@pytest.mark.parametrize("case", BAD_SCANS)
def test_bad_scan_files(tmp_path, case):
    make, error, match = BAD_SCANS[case]
    path = tmp_path / "scan.ply"
    make(path)
    with pytest.raises(error, match=match) as info:
        read_scan(path)
    assert "\n" not in str(info.value)
    proc = run_cli("info", path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and match in proc.stderr
    assert "Traceback" not in proc.stderr


def test_garbage_text_file(tmp_path):
    path = tmp_path / "scan.xyz"
    path.write_text("hello world\nthis is not\na point cloud\n")
    with pytest.raises(ScanReadError, match="expected rows of"):
        read_scan(path)
    path.write_bytes(b"\xff\xfe\x00\x81" * 100)
    with pytest.raises(ScanReadError, match="binary"):
        read_scan(path)


NOT_PEOPLE = {
    "few_points": (lambda r: make_body(800, rng=0).points, "at least 1000"),
    "cube": (lambda r: r.uniform(0, 1000, (20_000, 3)), "longer than it is broad"),
    "plane": (
        lambda r: np.c_[r.uniform(0, [1800, 500], (20_000, 2)), r.normal(0, 0.5, 20_000)],
        "depth",
    ),
    "kilometres": (lambda r: make_body(20_000, rng=0).points * 1e-6, "kilometres"),
}


@pytest.mark.parametrize("case", NOT_PEOPLE)
def test_clouds_that_are_not_standing_people(tmp_path, case):
    make, match = NOT_PEOPLE[case]
    points = make(np.random.default_rng(0))
    with pytest.raises(NotAHumanScanError, match=match):
        prepare_scan(points)
    path = write_ply(tmp_path / "thing.ply", points, dtype=np.float64)
    proc = run_cli("info", path)
    assert proc.returncode == 2 and match in proc.stderr and "Traceback" not in proc.stderr


def test_landmark_file_missing_what_a_marker_needs(tmp_path):
    landmarks, _ = constructed_landmarks()
    del landmarks["Lt. Tragion"]
    path = write_landmarks(tmp_path / "s.lnd", landmarks)
    with pytest.raises(LandmarkError, match=r"Lt\. Tragion \(for head\)"):
        truth_markers(read_landmarks(path))
    proc = run_cli("truth", path)
    assert proc.returncode == 2 and "Lt. Tragion (for head)" in proc.stderr


def test_landmark_file_without_landmark_block(tmp_path):
    path = tmp_path / "s.lnd"
    path.write_text("SUBJECT_ID = 1\nnothing here\n")
    with pytest.raises(LandmarkError, match="'AUX =' and 'END ='"):
        read_landmarks(path)
    assert run_cli("truth", tmp_path / "absent.lnd").returncode == 2


def test_every_error_is_a_geomark_error():
    for error in (ScanReadError, LandmarkError, NotAHumanScanError):
        assert issubclass(error, GeomarkError)
