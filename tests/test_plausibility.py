"""geomark.plausibility: each rule on hand-built marker sets with a known answer."""

from __future__ import annotations

import numpy as np
import pytest

from geomark import plausibility
from geomark.errors import InputError
from geomark.markers import MARKER_NAMES, MarkerSet
from geomark.plausibility import plausibility_flags, to_caesar

STATURE = 1750.0
INDEX = {name: i for i, name in enumerate(MARKER_NAMES)}

#: A plausible adult of 1750 mm in the CAESAR pose (x left, z up, mm): every
#: length and height inside the ranges real adults span.
PLAUSIBLE = np.array(
    [
        [0, 0, 1620],  # head
        [200, 0, 1400],  # shoulders
        [-200, 0, 1400],
        [240, 10, 1110],  # elbows
        [-240, 10, 1110],
        [270, -20, 850],  # wrists
        [-270, -20, 850],
        [85, -20, 900],  # hips
        [-85, -20, 900],
        [100, 0, 490],  # knees
        [-100, 0, 490],
        [110, 20, 75],  # ankles
        [-110, 20, 75],
    ],
    dtype=np.float64,
)

#: (marker a, marker b, radius mm) of the capsules the test body is made of.
LIMBS = [
    ("left_shoulder", "left_elbow", 45),
    ("left_elbow", "left_wrist", 35),
    ("right_shoulder", "right_elbow", 45),
    ("right_elbow", "right_wrist", 35),
    ("left_hip", "left_knee", 55),
    ("left_knee", "left_ankle", 45),
    ("right_hip", "right_knee", 55),
    ("right_knee", "right_ankle", 45),
]


def body_points(markers, rng=0):
    """Surface points of a crude body around the markers: capsules for the
    limbs, an elliptic cylinder for the torso (hips to 60 mm above the
    shoulders, 170 mm half-width), a sphere for the head."""
    rng = np.random.default_rng(rng)
    m = dict(zip(MARKER_NAMES, markers))
    parts = []
    for a, b, radius in LIMBS:
        t = rng.random(3000)
        angle = rng.uniform(0, 2 * np.pi, 3000)
        axis = m[b] - m[a]
        unit = axis / np.linalg.norm(axis)
        u = np.cross(unit, [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(unit, u)
        ring = radius * (np.cos(angle)[:, None] * u + np.sin(angle)[:, None] * v)
        parts.append(m[a] + t[:, None] * axis + ring)
    z = rng.uniform(m["left_hip"][2] - 80, m["left_shoulder"][2] + 60, 20000)
    angle = rng.uniform(0, 2 * np.pi, 20000)
    parts.append(np.column_stack([170 * np.cos(angle), 110 * np.sin(angle), z]))
    direction = rng.normal(size=(4000, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    parts.append(m["head"] + 100 * direction)
    return np.concatenate(parts)


def flagged(flags):
    """{marker: flags} of the flagged markers only."""
    return {name: f for name, f in flags.items() if f}


def moved(name, delta, markers=PLAUSIBLE):
    out = markers.copy()
    out[INDEX[name]] += delta
    return out


def test_a_plausible_set_has_no_flag():
    assert flagged(plausibility_flags(PLAUSIBLE, stature=STATURE)) == {}
    points = body_points(PLAUSIBLE)
    assert flagged(plausibility_flags(PLAUSIBLE, stature=STATURE, points=points)) == {}


def test_flags_name_their_rule_and_every_marker():
    flags = plausibility_flags(moved("left_shoulder", [0, 0, 150]), stature=STATURE)
    assert list(flags) == list(MARKER_NAMES)
    assert all(flag.startswith("implausible:") for f in flags.values() for flag in f)


def test_a_raised_shoulder_fires_shoulder_level_on_that_shoulder():
    flags = plausibility_flags(moved("left_shoulder", [0, 0, 150]), stature=STATURE)
    assert "implausible:shoulder_level" in flags["left_shoulder"]
    assert not flags["right_shoulder"]
    # with the body's surface too: the other shoulder stays unflagged
    points = body_points(PLAUSIBLE)
    flags = plausibility_flags(moved("left_shoulder", [0, 0, 150]), stature=STATURE, points=points)
    assert "implausible:shoulder_level" in flags["left_shoulder"]
    assert "implausible:above_shoulder_top" in flags["left_shoulder"]
    assert not flags["right_shoulder"]


def test_a_wrist_behind_its_elbow_is_flagged_and_one_bent_forwards_is_not():
    back = plausibility_flags(moved("right_wrist", [0, 60, 0]), stature=STATURE)
    assert "implausible:forearm_backwards" in back["right_wrist"]
    assert not any("forearm_backwards" in f for f in back["left_wrist"])
    # a forearm bent 60 degrees forwards is how people stand
    forwards = plausibility_flags(moved("left_wrist", [0, -200, 120]), stature=STATURE)
    assert "implausible:forearm_backwards" not in forwards["left_wrist"]


def test_a_hip_far_in_front_of_its_knee_is_flagged_and_a_slight_lean_is_not():
    # hands held in front of the pelvis taken for its front: the hip 200 mm forwards
    ahead = plausibility_flags(moved("left_hip", [0, -200, 0]), stature=STATURE)
    assert "implausible:thigh_upright" in ahead["left_hip"]
    assert not any("thigh_upright" in f for f in ahead["right_hip"])
    behind = plausibility_flags(moved("right_hip", [0, 200, 0]), stature=STATURE)
    assert "implausible:thigh_upright" in behind["right_hip"]
    # 40 mm is a thigh a few degrees off vertical
    slight = plausibility_flags(moved("left_hip", [0, -40, 0]), stature=STATURE)
    assert not any("thigh_upright" in f for f in slight["left_hip"])


def test_a_shoulder_on_the_upper_arm_is_far_below_the_top_of_the_shoulder():
    # raised arm: the shoulder placed 120 mm down the arm, as real scans show
    points = body_points(PLAUSIBLE)
    flags = plausibility_flags(
        moved("right_shoulder", [-40, 0, -130]), stature=STATURE, points=points
    )
    assert "implausible:below_shoulder_top" in flags["right_shoulder"]
    assert not flags["left_shoulder"]


def test_both_knees_on_one_leg_fire_same_leg_on_the_misplaced_knee():
    markers = moved("right_knee", [180, 0, 0])  # right knee on the left leg
    flags = plausibility_flags(markers, stature=STATURE)
    assert "implausible:same_leg" in flags["right_knee"]
    assert "implausible:same_leg" not in flags["left_knee"]


def test_knees_in_one_leg_section_fire_same_leg_from_the_surface():
    # 90 mm apart (more than the marker-only gap) but both inside the left
    # leg's section of a body whose legs are apart
    markers = moved("right_knee", [150, 0, 0])
    markers[INDEX["left_knee"]] += [40, 0, 0]
    points = body_points(PLAUSIBLE)
    assert "implausible:same_leg" not in plausibility_flags(markers, stature=STATURE)["right_knee"]
    flags = plausibility_flags(markers, stature=STATURE, points=points)
    assert "implausible:same_leg" in flags["right_knee"]


def test_a_hip_at_the_midline_is_outside_its_side_of_the_pelvis():
    markers = moved("left_hip", [-80, 0, 0])
    flags = plausibility_flags(markers, stature=STATURE)
    assert {"implausible:side", "implausible:symmetry"} <= set(flags["left_hip"])
    assert not flags["right_hip"]


def test_a_hip_outside_the_body_fires_hip_outside_pelvis():
    markers = moved("right_hip", [-140, 0, 0])  # 225 mm out, past the 170 mm torso
    flags = plausibility_flags(markers, stature=STATURE, points=body_points(PLAUSIBLE))
    assert "implausible:hip_outside_pelvis" in flags["right_hip"]
    assert "implausible:hip_outside_pelvis" not in flags["left_hip"]


def test_a_too_long_forearm_blames_the_wrist():
    markers = moved("left_wrist", [60, 0, -200])  # forearm 470 mm at 1750 mm stature
    flags = plausibility_flags(markers, stature=STATURE)
    assert "implausible:segment_length" in flags["left_wrist"]
    assert "implausible:segment_ratio" in flags["left_wrist"]
    assert not flags["left_elbow"] and not flags["left_shoulder"]


def test_an_elbow_moved_along_the_arm_is_blamed_by_both_segments():
    # the elbow 120 mm up the arm: upper arm short, forearm long
    markers = moved("right_elbow", [-15, 0, 150])
    flags = plausibility_flags(markers, stature=STATURE)
    assert "implausible:segment_length" in flags["right_elbow"]
    assert not flags["right_shoulder"] and not flags["right_wrist"]


def test_a_short_thigh_on_one_side_blames_the_hip():
    markers = moved("left_hip", [0, 0, -120])
    flags = plausibility_flags(markers, stature=STATURE)
    assert "implausible:segment_ratio" in flags["left_hip"]
    assert "implausible:symmetry" in flags["left_hip"]
    assert not flags["right_hip"] and not flags["left_knee"]


def test_a_knee_too_low_fires_height():
    markers = moved("left_knee", [0, 0, -160])
    markers = moved("right_knee", [0, 0, -160], markers)
    flags = plausibility_flags(markers, stature=STATURE)
    assert "implausible:height" in flags["left_knee"]
    assert "implausible:height" in flags["right_knee"]


def test_a_head_off_the_midline_fires_symmetry():
    flags = plausibility_flags(moved("head", [90, 0, 0]), stature=STATURE)
    assert flags["head"] == ["implausible:symmetry"]


def test_missing_markers_are_not_judged():
    markers = moved("left_elbow", [np.nan, np.nan, np.nan])
    flags = plausibility_flags(markers, stature=STATURE)
    assert flagged(flags) == {}


def test_bad_input_is_refused():
    with pytest.raises(InputError, match="marker array"):
        plausibility_flags(PLAUSIBLE[:5], stature=STATURE)
    with pytest.raises(InputError, match="stature"):
        plausibility_flags(PLAUSIBLE, stature=-1.0)
    with pytest.raises(InputError, match="body points"):
        plausibility_flags(PLAUSIBLE, stature=STATURE, points=np.zeros(6))


def test_to_caesar_undoes_the_input_frame():
    # a scan in metres lying along x: CAESAR = 1000 * R (p - origin)
    rotation = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    origin = np.array([0.1, 0.2, 0.3])
    in_input = PLAUSIBLE @ rotation / 1000.0 + origin
    ms = MarkerSet.from_array(
        in_input,
        units="m",
        frame={"rotation": rotation.tolist(), "origin": origin.tolist(), "scale_to_mm": 1000.0},
    )
    np.testing.assert_allclose(to_caesar(ms), PLAUSIBLE, atol=1e-9)
    with pytest.raises(InputError, match="frame"):
        to_caesar(MarkerSet.from_array(PLAUSIBLE))


def test_constants_match_ansur():
    computed = plausibility.ansur_ranges()
    assert set(computed) == set(plausibility.ANSUR_RANGES)
    for name, row in plausibility.ANSUR_RANGES.items():
        np.testing.assert_allclose(row, computed[name], atol=1e-4, err_msg=name)
        low, median, high = row
        assert low < median < high, name


def test_hip_height_range_is_ansur_trochanterion_over_stature():
    from geomark.ansur import load_ansur

    columns = load_ansur().columns
    ratio = columns["trochanterionheight"] / columns["stature"]
    low, median, high = plausibility.ANSUR_RANGES["hip_height"]
    assert abs(low - np.percentile(ratio, 0.1)) < 1e-4
    assert abs(median - np.median(ratio)) < 1e-4
    assert abs(high - np.percentile(ratio, 99.9)) < 1e-4


def test_a_knee_between_the_legs_is_outside_the_body():
    # legs apart: the gap between them is no place for a knee
    markers = moved("left_knee", [-85, 0, 0])  # 15 mm left of the midline
    points = body_points(PLAUSIBLE)
    flags = plausibility_flags(markers, stature=STATURE, points=points)
    assert "implausible:outside_body" in flags["left_knee"]
    assert "implausible:outside_body" not in flags["right_knee"]


def test_touching_legs_each_knee_in_its_own_half():
    # legs together: one section at knee height, the knees 110 mm apart
    together = PLAUSIBLE.copy()
    for name, x in (("left_knee", 55), ("right_knee", -55), ("left_ankle", 60),
                    ("right_ankle", -60)):  # fmt: skip
        together[INDEX[name], 0] = x
    points = body_points(together)
    assert flagged(plausibility_flags(together, stature=STATURE, points=points)) == {}
    # the right knee placed in the left leg, 75 mm from the left knee
    markers = moved("right_knee", [130, 0, 0], together)
    markers[INDEX["left_knee"], 0] = 95
    flags = plausibility_flags(markers, stature=STATURE, points=points)
    assert "implausible:same_leg" in flags["right_knee"]
    assert "implausible:same_leg" not in flags["left_knee"]


def test_an_arm_longer_than_the_longest_arms_blames_its_longer_segment():
    # a straight left arm: upper arm 280 mm and forearm 380 mm, each within
    # its own range at 1750 mm stature, together longer than any adult's arm
    markers = PLAUSIBLE.copy()
    shoulder = markers[INDEX["left_shoulder"]]
    direction = np.array([40.0, 10.0, -290.0]) / np.linalg.norm([40.0, 10.0, -290.0])
    markers[INDEX["left_elbow"]] = shoulder + 280 * direction
    markers[INDEX["left_wrist"]] = shoulder + 660 * direction
    flags = plausibility_flags(markers, stature=STATURE)
    assert "implausible:segment_length" in flags["left_wrist"]
    assert not flags["left_elbow"] and not flags["left_shoulder"]
    # 40 mm shorter, it is a long but real arm
    markers[INDEX["left_wrist"]] = shoulder + 620 * direction
    assert (
        "implausible:segment_length"
        not in plausibility_flags(markers, stature=STATURE)["left_wrist"]
    )


def test_a_hip_down_at_the_crotch_fires_below_crotch():
    # the test body's crotch is where its torso ends, 80 mm below the hips
    points = body_points(PLAUSIBLE)
    markers = moved("left_hip", [0, 0, -60])
    flags = plausibility_flags(markers, stature=STATURE, points=points)
    assert "implausible:below_crotch" in flags["left_hip"]
    assert "implausible:below_crotch" not in flags["right_hip"]
