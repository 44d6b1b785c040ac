"""Marker names, sides, the MarkerSet and its JSON, and the lift to 3-D (geomark.markers)."""

import json

import numpy as np
import pytest
import shapely

from geomark.errors import InputError
from geomark.markers import (
    FLAG_DEPTH_FALLBACK,
    FLAG_OUTSIDE_HULL,
    MARKER_NAMES,
    SIDES,
    MarkerSet,
    lift_markers,
    marker_depths,
    other_side,
    side_sign,
    twin,
)
from geomark.project import coronal_frame, to_normalised


def test_sides_and_twins():
    assert SIDES == ("left", "right")
    assert [side_sign(s) for s in ("left", "right", "head", "")] == [1.0, -1.0, 0.0, 0.0]
    assert other_side("left") == "right" and other_side("right") == "left"
    assert other_side("head") is None
    twins = [twin(name) for name in MARKER_NAMES]
    assert twins[0] == "head" and sorted(twins) == sorted(MARKER_NAMES)
    assert all(twin(twin(name)) == name for name in MARKER_NAMES)
    assert twin("left_wrist") == "right_wrist"


def test_markerset_fills_missing_markers_and_checks_names():
    ms = MarkerSet({"head": [1.0, 2.0, 3.0]}, flags={"head": ["inferred"]})
    assert ms.to_array().shape == (13, 3)
    assert np.isnan(ms["left_knee"]).all() and ms.flags["left_knee"] == []
    with pytest.raises(InputError, match="marker names"):
        MarkerSet({"nose": [0.0, 0.0, 0.0]})
    with pytest.raises(InputError, match="3 coordinates"):
        MarkerSet({"head": [0.0, 0.0]})
    with pytest.raises(InputError, match=r"\(13, 3\)"):
        MarkerSet.from_array(np.zeros((12, 3)))


def test_json_round_trip_keeps_every_field_and_nan_is_null():
    array = np.arange(39, dtype=float).reshape(13, 3)
    array[4] = np.nan
    ms = MarkerSet.from_array(
        array,
        flags={"right_elbow": ["inferred"]},
        units="m",
        method="maier2011",
        scan="a.ply",
        frame={"stature": 1.75, "floor": 0.1, "up": np.array([0.0, 0.0, 1.0])},
        seconds=0.5,
    )
    data = json.loads(ms.to_json())
    # no uncertainty known: no key, the JSON as before the field existed
    assert set(data) == {"scan", "units", "method", "markers", "flags", "frame", "seconds"}
    assert data["markers"]["right_elbow"] == [None, None, None]
    assert data["frame"] == {"stature": 1.75, "floor": 0.1, "up": [0.0, 0.0, 1.0]}
    back = MarkerSet.from_json(ms.to_json())
    np.testing.assert_array_equal(back.to_array(), array)
    assert (back.units, back.method, back.scan, back.seconds) == ("m", "maier2011", "a.ply", 0.5)
    assert back.flags == ms.flags and back.frame["stature"] == 1.75
    with pytest.raises(InputError, match="unparsable"):
        MarkerSet.from_json("{")
    with pytest.raises(InputError, match="missing"):
        MarkerSet.from_dict({"markers": {"head": [0, 0, 0]}})


def test_marker_depths_mid_way_between_front_and_back():
    rng = np.random.default_rng(0)
    # a slab: height 0..1, lateral -0.1..0.1, depth between -0.05 and 0.15
    slab = rng.uniform([0, -0.1, -0.05], [1, 0.1, 0.15], (20_000, 3))
    slab[:, 2] = np.where(rng.random(len(slab)) < 0.5, -0.05, 0.15)  # front and back only
    markers = np.array([[0.5, 0.0], [0.2, 0.05], [0.5, 0.5]])
    depth, fallback = marker_depths(markers, slab, radius=0.01)
    np.testing.assert_allclose(depth[:2], 0.05, atol=1e-3)
    # far outside the body: not measured there, flagged, section mid-depth used
    assert fallback.tolist() == [False, False, True]
    quarter, _ = marker_depths(markers[:1], slab, radius=0.01, fractions=0.25)
    np.testing.assert_allclose(quarter, -0.05 + 0.25 * 0.2, atol=1e-3)


def test_marker_depths_read_the_points_near_each_marker_and_nowhere_else():
    rng = np.random.default_rng(3)
    points = rng.uniform([0, -0.3, -0.1], [1, 0.3, 0.1], (30_000, 3))
    markers = np.vstack([rng.uniform([0, -0.3], [1, 0.3], (40, 2)), [[-0.5, 0.0], [np.nan, 0.0]]])
    depth, fallback = marker_depths(markers, points, radius=0.01, fractions=0.3)
    for (height, lateral), d, fell in zip(markers[:40], depth, fallback):
        # brute force: the first of r, 2r, 4r with 10 points within it
        gap = np.hypot(points[:, 0] - height, points[:, 1] - lateral)
        r = next(r for r in (0.01, 0.02, 0.04) if (gap < r).sum() >= 10)
        front, back = np.percentile(points[gap < r, 2], [2.0, 98.0])
        assert not fell and d == pytest.approx(front + 0.3 * (back - front), abs=1e-12)
    # below the feet nothing is near (no section either), and a marker not found has no depth
    assert fallback[40:].tolist() == [True, True] and depth[40:].tolist() == [0.0, 0.0]


def test_lift_markers_back_to_the_input_frame_with_flags():
    rng = np.random.default_rng(1)
    # a box-shaped "body" 1700 mm tall, 400 wide, 200 deep, in its own frame
    body = rng.uniform([-200, -100, 0], [200, 100, 1700], (40_000, 3))
    frame = coronal_frame(body)
    points = to_normalised(body, frame, with_depth=True)
    markers2d = np.column_stack([np.linspace(0.1, 0.9, 13), np.zeros(13)])
    markers2d[MARKER_NAMES.index("left_wrist")] = [0.5, 0.5]  # outside the body
    hull = shapely.box(0.0, -0.12, 1.0, 0.12)  # (height, lateral) of the box
    lifted, flags = lift_markers(markers2d, points, frame, hull, radius=0.01)
    assert lifted.shape == (13, 3)
    np.testing.assert_allclose(to_normalised(lifted, frame)[:, 0], markers2d[:, 0], atol=1e-9)
    assert flags["left_wrist"] == [FLAG_OUTSIDE_HULL, FLAG_DEPTH_FALLBACK]
    assert flags["head"] == [] and flags["right_wrist"] == []
    # the unmeasured wrist takes the depth of its measured twin (to the
    # round-off of the two frame changes, which differ with the points' x and z)
    depth = to_normalised(lifted, frame, with_depth=True)[:, 2]
    i, j = MARKER_NAMES.index("left_wrist"), MARKER_NAMES.index("right_wrist")
    assert depth[i] == pytest.approx(depth[j], rel=0, abs=1e-12)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"markers": {"head": ["a", "b", "c"]}}, "marker 'head' as 3 numbers"),
        ({"flags": 5}, "flags as a mapping"),
        ({"flags": {"head": "inferred"}}, "flags of 'head' as a list of strings"),
        ({"flags": {"head": [1]}}, "flags of 'head'"),
        ({"units": "furlong"}, "units 'mm', 'cm' or 'm'"),
        ({"seconds": "long"}, "seconds as a number"),
        ({"frame": [1, 2]}, "frame as an object"),
        ({"uncertainty": [1.0]}, "uncertainty as a mapping"),
        ({"uncertainty": {"nose": 1.0}}, "uncertainty of marker names"),
        ({"uncertainty": {"head": -1.0}}, "uncertainty of 'head' as a finite radius >= 0"),
    ],
)
def test_malformed_marker_json_is_an_input_error(change, message):
    data = MarkerSet.from_array(np.zeros((13, 3))).to_dict()
    if "markers" in change:
        change = {"markers": data["markers"] | change["markers"]}
    with pytest.raises(InputError, match=message):
        MarkerSet.from_dict(data | change)
