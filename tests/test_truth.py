import numpy as np
import pytest
from generic import PELVIS, PELVIS_HIPS, constructed_landmarks, rotation_z

from geomark import MARKER_NAMES, LandmarkError, Landmarks, truth_markers
from geomark.truth import hip_joint_centres


def test_truth_markers_of_constructed_subject():
    landmarks, expected = constructed_landmarks()
    markers = truth_markers(landmarks)
    assert markers.method == "truth" and markers.units == "mm"
    for name in MARKER_NAMES:
        np.testing.assert_allclose(markers[name], expected[name], atol=1e-9, err_msg=name)


def test_hip_joint_centres_signs_both_sides():
    psis_mid = (np.array(PELVIS["Lt. PSIS"]) + PELVIS["Rt. PSIS"]) / 2
    left, right = hip_joint_centres(PELVIS["Lt. ASIS"], PELVIS["Rt. ASIS"], psis_mid)
    np.testing.assert_allclose(left, PELVIS_HIPS["left_hip"])
    np.testing.assert_allclose(right, PELVIS_HIPS["right_hip"])
    # the left hip is on the subject's left (+x), both behind (+y) and below the ASIS
    assert left[0] > 0 > right[0]
    assert left[1] > 0 and right[1] > 0
    assert left[2] < 1000 and right[2] < 1000


@pytest.mark.parametrize("degrees", [90.0, -135.0])
def test_hip_joint_centres_follow_the_pelvis_when_it_turns(degrees):
    rot = rotation_z(degrees)
    turned = {name: rot @ np.array(xyz) for name, xyz in PELVIS.items()}
    psis_mid = (turned["Lt. PSIS"] + turned["Rt. PSIS"]) / 2
    left, right = hip_joint_centres(turned["Lt. ASIS"], turned["Rt. ASIS"], psis_mid)
    np.testing.assert_allclose(left, rot @ PELVIS_HIPS["left_hip"], atol=1e-9)
    np.testing.assert_allclose(right, rot @ PELVIS_HIPS["right_hip"], atol=1e-9)


def test_hip_joint_centres_of_a_tilted_pelvis_stay_in_the_pelvic_frame():
    # PSIS higher than ASIS (pelvis tilted forward): the posterior axis is the
    # ASIS→PSIS direction, the inferior axis turns with it
    psis_mid = np.array([0.0, 100.0, 1100.0])
    left, _ = hip_joint_centres([100.0, 0, 1000], [-100.0, 0, 1000], psis_mid)
    posterior = np.array([0.0, 1.0, 1.0]) / np.sqrt(2)
    inferior = np.array([0.0, 1.0, -1.0]) / np.sqrt(2)
    expected = np.array([0, 0, 1000.0]) + 200 * (
        0.36 * np.array([1.0, 0, 0]) + 0.22 * posterior + 0.30 * inferior
    )
    np.testing.assert_allclose(left, expected, atol=1e-9)


def test_missing_landmarks_are_named_with_the_marker_needing_them():
    landmarks, _ = constructed_landmarks()
    del landmarks["Rt. Radial Styloid"]
    del landmarks["Lt. PSIS"]
    with pytest.raises(LandmarkError) as info:
        truth_markers(Landmarks(landmarks))
    message = str(info.value)
    assert "Rt. Radial Styloid (for right_wrist)" in message
    assert "Lt. PSIS (for left_hip, right_hip)" in message
    assert "\n" not in message


def test_coincident_asis_is_an_error():
    with pytest.raises(LandmarkError, match="distinct"):
        hip_joint_centres([0, 0, 0], [0, 0, 0], [0, 1, 0])
