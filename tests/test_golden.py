"""The golden method: markers at proportional heights on the skeleton, no SOM (geomark.golden)."""

import types

import numpy as np
import pytest
from generic import SAMPLES

from geomark.errors import InputError, NotAHumanScanError
from geomark.estimate import METHODS, Method, estimate_markers
from geomark.evaluate import marker_errors
from geomark.golden import Golden
from geomark.io import read_landmarks, read_scan
from geomark.label.golden import HEIGHTS, arm_markers, check_heights, golden_markers, leg_markers
from geomark.markers import MARKER_NAMES
from geomark.viz import PANELS, plot_stages

#: Largest error (mm) allowed per joint on the two samples: every one is well
#: below the distance between a joint and its fellow on the other side (190 mm
#: for the hips, 220 for the knees, over 400 for the arms), so a left/right
#: swap fails; knees and ankles lie within 25 mm, so a knee searched 0.035 of
#: stature (60 mm) off its height fails too.
BOUNDS = {
    "head": 20.0,
    "shoulder": 70.0,
    "elbow": 100.0,
    "wrist": 30.0,
    "hip": 60.0,
    "knee": 40.0,
    "ankle": 30.0,
}
STEMS = ("subject_000", "subject_001")
#: The markers filled in: subject_001's left arm meets the torso at the elbow
#: in the coronal plane, too short a line to show its direction, so its
#: shoulder and elbow are the right arm's, mirrored.
INFERRED = {"subject_000": set(), "subject_001": {"left_shoulder", "left_elbow"}}


@pytest.fixture(scope="module")
def samples():
    """(scan, truth) of the two samples."""
    from geomark.truth import truth_markers

    return {
        stem: (
            read_scan(SAMPLES / f"{stem}.ply"),
            truth_markers(read_landmarks(SAMPLES / f"{stem}.lnd")),
        )
        for stem in STEMS
    }


@pytest.fixture(scope="module")
def fitted(samples):
    return {stem: Golden(random_state=0).fit(scan) for stem, (scan, _) in samples.items()}


@pytest.mark.parametrize("stem", STEMS)
def test_markers_lie_within_their_bounds_of_truth(samples, fitted, stem):
    markers, truth = fitted[stem].markers_, samples[stem][1]
    assert (markers.method, markers.units) == ("golden", "mm")
    points = markers.to_array()
    assert points.shape == (13, 3) and np.isfinite(points).all()
    errors = marker_errors(markers, truth)
    bounds = np.array([BOUNDS[name.rpartition("_")[2]] for name in MARKER_NAMES])
    assert np.all(errors < bounds), dict(zip(MARKER_NAMES, errors.round(1)))
    inferred = {name for name, flags in markers.flags.items() if "inferred" in flags}
    assert inferred == INFERRED[stem]


@pytest.mark.parametrize("stem", STEMS)
def test_markers_are_in_the_scans_frame(samples, fitted, stem):
    scan = samples[stem][0]
    points = fitted[stem].markers_.to_array()
    low, high = scan.points.min(axis=0), scan.points.max(axis=0)
    assert np.all((points >= low) & (points <= high))
    # the subject's left is +x: every left marker lies left of its right one
    for joint in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
        left, right = (points[MARKER_NAMES.index(f"{side}_{joint}")] for side in ("left", "right"))
        assert left[0] > right[0] + 100.0, joint


def test_heights_are_the_published_proportions():
    # Drillis & Contini (1966) heights of a standing person; the shoulder joint
    # centre 17 % of the upper arm (0.186) below the acromion (0.818)
    assert dict(HEIGHTS) == pytest.approx(
        {
            "head": 0.930,
            "shoulder": 0.818 - 0.17 * 0.186,
            "elbow": 0.630,
            "wrist": 0.485,
            "hip": 0.530,
            "knee": 0.285,
            "ankle": 0.039,
        }
    )
    with pytest.raises(TypeError):
        HEIGHTS["knee"] = 0.3


@pytest.mark.parametrize("arm_rule", ["hand", "height"])
def test_markers_sit_at_their_heights(fitted, arm_rule):
    stages = fitted["subject_000"].stages_
    labelling = golden_markers(stages.skeleton, arm_rule=arm_rule)
    height = {name: labelling.markers[name][0] for name in MARKER_NAMES}
    placed = ["head", "hip", "knee", "ankle", "shoulder"]
    placed += ["elbow", "wrist"] if arm_rule == "height" else []
    for name in MARKER_NAMES:
        if name.rpartition("_")[2] in placed:
            # the skeleton's nodes lie 0.005 apart in height
            assert abs(height[name] - HEIGHTS[name.rpartition("_")[2]]) < 0.005, name
    if arm_rule == "hand":
        # by their lengths from the hand an abducted arm's joints lie higher
        for name in ("left_elbow", "right_elbow", "left_wrist", "right_wrist"):
            assert height[name] > HEIGHTS[name.rpartition("_")[2]] + 0.01, name


def test_changed_heights_move_the_markers(samples, fitted):
    scan = samples["subject_000"][0]
    lower = Golden(heights={"knee": 0.25}, random_state=0).fit(scan)
    knees = [MARKER_NAMES.index(f"{side}_knee") for side in ("left", "right")]
    assert lower.stages_.markers2d[knees, 0] == pytest.approx(0.25, abs=0.005)
    moved = np.linalg.norm(
        lower.markers_.to_array() - fitted["subject_000"].markers_.to_array(), axis=1
    )
    # the knees drop 0.035 of a 1.7 m stature; the other markers stay
    assert np.all(moved[knees] > 40.0)
    assert np.all(
        np.delete(moved, knees + [MARKER_NAMES.index("left_hip"), MARKER_NAMES.index("right_hip")])
        == 0.0
    )


def test_the_same_seed_gives_the_same_markers(samples, fitted):
    scan = samples["subject_001"][0]
    again = Golden(random_state=0).fit(scan).markers_.to_array()
    assert np.array_equal(again, fitted["subject_001"].markers_.to_array())


def test_stages_have_one_run_without_centres_and_draw(samples, fitted):
    stages = fitted["subject_001"].stages_
    assert len(stages.runs) == 1 and stages.segmentation.centres.shape == (0, 2)
    assert {"head", "left_arm", "right_arm", "left_leg", "right_leg"} <= set(stages.parts)
    assert stages.run_markers2d.shape == (1, 13, 2)
    assert "segment" not in stages.seconds and stages.seconds["label"] >= 0.0
    fig = plot_stages(stages, truth=samples["subject_001"][1])
    assert len(fig.axes) == len(PANELS)
    assert fig.get_suptitle().startswith("golden subject_001.ply")
    # the lattice panel draws no centres: only the scan's points are in it
    assert all(len(line.get_xdata()) == 0 for line in fig.axes[1].lines)


def test_estimate_markers_runs_the_registered_method(monkeypatch, samples, fitted):
    if "golden" not in METHODS:
        method = Method("golden", Golden, types.MappingProxyType({}), "golden (test)")
        monkeypatch.setitem(METHODS, "golden", method)
    scan = samples["subject_001"][0]
    markers = estimate_markers(scan, method="golden", rng=0)
    assert np.array_equal(markers.to_array(), fitted["subject_001"].markers_.to_array())


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"heights": {"knee": 2.0}}, "expected heights['knee'] in (0, 1), got 2.0"),
        ({"heights": {"toe": 0.01}}, "expected heights of ['head', 'shoulder', "),
        ({"heights": [0.3]}, "expected heights as a dict, got list"),
        ({"heights": {"knee": 0.6}}, "expected heights rising ankle < knee < hip"),
        ({"heights": {"wrist": 0.3}}, "expected heights rising ankle < knee < hip"),
        ({"arm_rule": "elbow"}, "expected arm_rule one of 'hand', 'height', got 'elbow'"),
        ({"min_limb_length": -1}, "expected min_limb_length in [0, inf], got -1"),
        ({"alpha": 0}, "expected alpha in (0, inf), got 0"),
    ],
)
def test_bad_parameters_give_one_line(samples, params, message):
    with pytest.raises(InputError) as info:
        Golden(**params).fit(samples["subject_001"][0])
    assert str(info.value).startswith(message) and "\n" not in str(info.value)


def test_check_heights_keeps_the_others():
    heights = check_heights({"hip": 0.52})
    assert heights["hip"] == 0.52
    assert {k: v for k, v in heights.items() if k != "hip"} == {
        k: v for k, v in HEIGHTS.items() if k != "hip"
    }


def on_line(a, b, height):
    """The point of the straight line through a and b (height, lateral) at ``height``."""
    a, b = np.asarray(a), np.asarray(b)
    return a + (height - a[0]) / (b[0] - a[0]) * (b - a)


def test_a_straight_leg_has_its_joints_at_their_heights_on_its_line():
    foot, crotch = [0.0, 0.12], [0.45, 0.06]
    joints = leg_markers(np.linspace(foot, crotch, 91), HEIGHTS)
    for joint in ("ankle", "knee"):
        # on the line, within its nodes' spacing (0.005) of the height
        expected = on_line(foot, crotch, joints[joint][0])
        assert joints[joint] == pytest.approx(expected, abs=1e-12)
        assert joints[joint][0] == pytest.approx(HEIGHTS[joint], abs=0.005)
    # the hip above the crotch: on the line through ankle and knee, continued
    assert joints["hip"] == pytest.approx(on_line(foot, crotch, HEIGHTS["hip"]), abs=1e-12)


def test_a_straight_arm_has_its_joints_at_their_lengths_from_the_hand():
    hand, armpit = np.array([0.40, 0.30]), np.array([0.72, 0.14])
    joints = arm_markers(np.linspace(hand, armpit, 65), HEIGHTS)
    direction = (armpit - hand) / np.linalg.norm(armpit - hand)
    # the shoulder on the arm's line continued, at the shoulder's height
    assert joints["shoulder"] == pytest.approx(on_line(hand, armpit, HEIGHTS["shoulder"]))
    # the elbow 0.630 - 0.377 and the wrist 0.485 - 0.377 of stature from the hand
    assert joints["elbow"] == pytest.approx(hand + 0.253 * direction)
    assert joints["wrist"] == pytest.approx(hand + 0.108 * direction)
    by_height = arm_markers(np.linspace(hand, armpit, 65), HEIGHTS, arm_rule="height")
    assert by_height["elbow"] == pytest.approx(on_line(hand, armpit, 0.630), abs=0.003)


def test_a_stump_of_an_arm_gives_no_joints():
    # the end of a hand that meets the thigh: too short for a direction or a wrist
    stump = np.array([[0.42, -0.20], [0.42, -0.19], [0.425, -0.18]])
    assert arm_markers(stump, HEIGHTS) == {}


def test_a_pole_is_not_a_person():
    rng = np.random.default_rng(3)
    angle, z = rng.uniform(0, 2 * np.pi, 20_000), rng.uniform(0, 1700, 20_000)
    pole = np.column_stack([100 * np.cos(angle), 100 * np.sin(angle), z])
    with pytest.raises(NotAHumanScanError):
        Golden(random_state=0).fit(pole)
