import numpy as np
import pytest
from generic import constructed_landmarks

from geomark import FEATURE_NAMES, InputError, MarkerSet, segment_features, truth_markers


def test_features_of_constructed_markers():
    landmarks, expected = constructed_landmarks()
    ms = truth_markers(landmarks)
    ms.frame["stature"] = 1750.0
    (row,) = segment_features([ms])
    e = {k: np.array(v) for k, v in expected.items()}
    by_name = dict(zip(FEATURE_NAMES, row))
    assert by_name["left_shank"] == pytest.approx(np.linalg.norm(e["left_knee"] - e["left_ankle"]))
    assert by_name["right_upper_arm"] == pytest.approx(
        np.linalg.norm(e["right_elbow"] - e["right_shoulder"])
    )
    assert by_name["hip_breadth"] == pytest.approx(172.8)  # 2 × 0.36 × PW, PW = 240
    assert by_name["hip_height"] == pytest.approx(928.0)
    assert by_name["height"] == 1750.0


def test_features_use_the_frame_up_floor_and_units():
    arr = np.zeros((13, 3))
    arr[7:9] = [[0.1, 0.9, 0.0], [-0.1, 0.9, 0.0]]  # hips, 0.9 m along +y = up
    ms = MarkerSet.from_array(arr, units="m", frame={"up": [0, 2, 0], "floor": 0.1, "stature": 1.7})
    row = segment_features(ms)[0]
    assert row[FEATURE_NAMES.index("hip_height")] == pytest.approx(800.0)
    assert row[FEATURE_NAMES.index("hip_breadth")] == pytest.approx(200.0)
    assert row[FEATURE_NAMES.index("height")] == pytest.approx(1700.0)


def test_missing_stature_is_an_error():
    with pytest.raises(InputError, match="stature"):
        segment_features([MarkerSet.from_array(np.zeros((13, 3)))])


def test_an_unusable_stature_is_an_error():
    ms = MarkerSet.from_array(np.zeros((13, 3)))
    for stature in (-1.0, 0.0, float("nan"), float("inf"), "tall"):
        with pytest.raises(InputError, match="stature"):
            segment_features([ms], statures=[stature])
    ms.frame["stature"] = -1750.0
    with pytest.raises(InputError, match="> 0, got -1750.0"):
        segment_features(ms)
    with pytest.raises(InputError, match="MarkerSet"):
        segment_features([ms.to_array()], statures=[1750.0])
    with pytest.raises(InputError, match="sequence"):
        segment_features([ms], statures=1750.0)
