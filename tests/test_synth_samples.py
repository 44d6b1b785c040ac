"""The shipped data_samples/ (made by geomark.synth.make_samples): no torch needed."""

from __future__ import annotations

import json

import numpy as np
import pytest
from generic import SAMPLES
from scipy.spatial import cKDTree

from geomark.io import read_landmarks, read_scan
from geomark.markers import MARKER_NAMES, MarkerSet
from geomark.truth import truth_markers

STEMS = [f"subject_{i:03d}" for i in range(6)]


@pytest.fixture(scope="module")
def records():
    return {stem: json.loads((SAMPLES / f"{stem}.json").read_text()) for stem in STEMS}


def test_samples_are_small_and_complete():
    files = sorted(p.name for p in SAMPLES.iterdir() if p.suffix in (".ply", ".lnd", ".json"))
    assert files == sorted(f"{s}.{k}" for s in STEMS for k in ("ply", "lnd", "json"))
    assert sum(p.stat().st_size for p in SAMPLES.iterdir()) <= 20 * 2**20
    assert "make_samples" in (SAMPLES / "README.md").read_text()


def test_three_men_three_women_from_three_sites(records):
    genders = [r["gender"] for r in records.values()]
    assert genders.count("male") == 3 and genders.count("female") == 3
    assert {r["site"] for r in records.values()} == {"north_america", "italy", "netherlands"}


@pytest.mark.parametrize("stem", STEMS)
def test_sample_scan_landmarks_and_truth_agree(stem, records):
    record = records[stem]
    scan = read_scan(SAMPLES / f"{stem}.ply")
    assert 150_000 <= len(scan.points) <= 300_000
    assert len(scan.points) == record["n_points"]
    landmarks = read_landmarks(SAMPLES / f"{stem}.lnd")
    truth = truth_markers(landmarks)
    stored = MarkerSet.from_dict(record["truth"])
    np.testing.assert_allclose(truth.to_array(), stored.to_array(), atol=0.01)
    assert set(record["truth"]["markers"]) == set(MARKER_NAMES)
    # landmarks are skin points: the scan passes close to (nearly) all of them
    dist = cKDTree(scan.points).query(np.array(list(landmarks.points.values())))[0]
    assert np.median(dist) < 6.0
    # markers, scan and floor share one frame
    floor = record["frame"]["floor"]
    assert abs(scan.points[:, 2].max() - floor - record["stature"]) < 20
    assert 40 < truth["left_ankle"][2] - floor < 130


def test_one_sample_has_the_platform_and_offset(records):
    with_platform = [s for s, r in records.items() if r["scanner"]["platform"]]
    assert len(with_platform) == 1
    record = records[with_platform[0]]
    offset = record["scanner"]["platform_offset"]
    assert 992 <= offset <= 1000 and record["frame"]["floor"] == -offset
    points = read_scan(SAMPLES / f"{with_platform[0]}.ply").points
    assert points[:, 2].min() < -offset - 40


def test_one_sample_has_missing_data(records):
    dropped = [s for s, r in records.items() if r["scanner"]["drop_regions"]]
    assert len(dropped) == 1
    region = records[dropped[0]]["scanner"]["drop_regions"][0]
    points = read_scan(SAMPLES / f"{dropped[0]}.ply").points
    near = np.linalg.norm(points - region["centre"], axis=1) < region["radius"]
    assert not near.any()
    # its truth markers are still all there (the landmarks are exact)
    assert np.isfinite(MarkerSet.from_dict(records[dropped[0]]["truth"]).to_array()).all()
