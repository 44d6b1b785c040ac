"""The maier2011 pipeline end to end on the procedural body and a sample (geomark.estimate)."""

import json

import bodies
import numpy as np
import pytest
from bodies import make_body
from generic import SAMPLES
from sklearn.base import clone

from geomark.errors import InputError, NotAHumanScanError
from geomark.estimate import METHODS, THESIS_RULES, Maier2011, estimate_markers
from geomark.evaluate import error_table, format_error_table, marker_errors
from geomark.io import Scan
from geomark.markers import FLAG_INFERRED, MARKER_NAMES, MarkerSet, marker_depths

N_POINTS = 30_000
#: The procedural body's own knee and hip heights (fractions of stature):
#: with them the pipeline should find every joint closely.
BODY_HEIGHTS = {"knee_height": bodies.KNEE_HEIGHT, "hip_height": bodies.HIP_HEIGHT}


@pytest.fixture(scope="module")
def body():
    return make_body(N_POINTS, rng=11)


@pytest.fixture(scope="module")
def estimate(body):
    return estimate_markers(body.points, rng=0, return_stages=True, **BODY_HEIGHTS)


def test_markers_close_to_the_known_joints(body, estimate):
    markers, _ = estimate
    errors = marker_errors(markers, body.truth)
    assert errors.shape == (13,)
    assert np.all(errors < 30.0), dict(zip(MARKER_NAMES, errors.round(1)))
    assert errors.mean() < 15.0
    assert not any(markers.flags.values())


def test_thesis_heights_place_knees_and_hips_at_its_heights(body):
    thesis_heights = {"knee_height": 0.25, "hip_height": 0.45, "hip_rule": "ankle_knee"}
    markers = estimate_markers(body.points, rng=0, **thesis_heights)
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, body.truth)))
    # thesis §3.3.4 searches knees at 0.25 and hips at 0.45 of stature; the
    # body has them at 0.285 and 0.52: so they are off by about that
    for side in ("left", "right"):
        assert errors[f"{side}_knee"] == pytest.approx(0.035 * body.stature, abs=15.0)
        assert errors[f"{side}_hip"] == pytest.approx(0.07 * body.stature, abs=25.0)
        assert errors[f"{side}_wrist"] < 30.0


def test_markerset_fields_and_stages(body, estimate):
    markers, stages = estimate
    assert isinstance(markers, MarkerSet)
    assert markers.method == "maier2011" and markers.units == "mm"
    assert markers.seconds > 0
    assert markers.frame and set(markers.frame) == set(stages["prepared"].frame.to_dict())
    for key in (
        "prepared",
        "frame",
        "points2d",
        "som_nodes",
        "som_links",
        "node_keep",
        "link_keep",
        "hull",
        "skeleton",
        "parts",
        "markers2d",
        "runs",
        "seconds",
    ):
        assert key in stages
    assert stages["som_nodes"].shape == (22, 2)
    assert stages["markers2d"].shape == (13, 2)
    # the normalised space: feet at 0, head at 1
    assert stages["points2d"][:, 0].min() == pytest.approx(0.0, abs=1e-9)
    assert stages["points2d"][:, 0].max() == pytest.approx(1.0)


def test_scan_name_is_kept(body):
    markers = estimate_markers(Scan(body.points, name="body.ply", units="mm"), rng=0)
    assert markers.scan == "body.ply"


def test_same_seed_same_markers_and_runs_are_averaged(body):
    a = estimate_markers(body.points, rng=5, n_runs=3, return_stages=True)
    b = estimate_markers(body.points, rng=5, n_runs=3)
    np.testing.assert_array_equal(a[0].to_array(), b.to_array())
    runs = a[1]["runs"]
    assert runs.shape == (3, 13, 2)
    np.testing.assert_allclose(a[1]["markers2d"], runs.mean(axis=0))


def test_estimator_class_and_registry(body):
    est = Maier2011(n_nodes=20, random_state=0)
    assert est.get_params()["n_nodes"] == 20 and est.get_params()["alpha"] == 0.025
    assert clone(est).get_params() == est.get_params()
    assert est.fit(body.points) is est
    assert est.markers_.to_array().shape == (13, 3)
    assert est.stages_["som_nodes"].shape == (20, 2)
    assert METHODS["maier2011"] == (Maier2011, {})
    assert estimate_markers(body.points, method="maier2011-thesis", rng=0).method == (
        "maier2011-thesis"
    )
    with pytest.raises(InputError, match="expected method"):
        estimate_markers(body.points, method="nope")
    with pytest.raises(InputError, match="expected parameters"):
        estimate_markers(body.points, no_such_parameter=1)
    with pytest.raises(InputError, match="n_runs"):
        estimate_markers(body.points, n_runs=0)


@pytest.mark.parametrize(
    "case",
    [
        {"platform": True},
        {"noise": 3.0, "outliers": 0.01},
        {"yaw": 40.0},
        {"units": "m"},
        {"arm_abduction": 15.0},
        {"arm_abduction": 35.0},
    ],
    ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()),
)
def test_robust_to_scan_conditions(case):
    body = make_body(N_POINTS, rng=3, **case)
    markers = estimate_markers(body.points, rng=0, **BODY_HEIGHTS)
    assert markers.units == body.truth.units
    errors = marker_errors(markers, body.truth)
    assert np.all(np.isfinite(markers.to_array()))
    assert np.all(errors < 50.0), dict(zip(MARKER_NAMES, errors.round(1)))


def test_missing_forearm_is_inferred_and_flagged():
    body = make_body(N_POINTS, rng=4, missing=("left_forearm",))
    markers = estimate_markers(body.points, rng=0, **BODY_HEIGHTS)
    assert FLAG_INFERRED in markers.flags["left_wrist"]
    assert FLAG_INFERRED not in markers.flags["right_wrist"]
    assert not markers.flags["left_shoulder"]
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, body.truth)))
    # mirrored from the right wrist of a symmetric body
    assert errors["left_wrist"] < 50.0 and errors["left_shoulder"] < 30.0


def test_not_a_human_scan():
    rng = np.random.default_rng(0)
    cube = rng.uniform(0, 1700, (20_000, 3))
    with pytest.raises(NotAHumanScanError):
        estimate_markers(cube, rng=0)
    # a pole is tall and thin like a body, but has no arms and only one "leg"
    angle = rng.uniform(0, 2 * np.pi, 20_000)
    pole = np.column_stack([100 * np.cos(angle), 100 * np.sin(angle), rng.uniform(0, 1700, 20_000)])
    with pytest.raises(NotAHumanScanError, match="CAESAR pose"):
        estimate_markers(pole, rng=0)


def test_legs_together_are_inferred_not_invented():
    body = make_body(N_POINTS, leg_spread=0.045, rng=1)  # ankles touching: one "leg"
    markers = estimate_markers(body.points, rng=0)
    inferred = [name for name in MARKER_NAMES if FLAG_INFERRED in markers.flags[name]]
    assert inferred and all(name.endswith(("hip", "knee", "ankle")) for name in inferred)
    assert np.all(np.isfinite(markers.to_array()))


def test_thesis_rules_run_and_give_every_marker(body):
    markers = estimate_markers(body.points, rng=0, **THESIS_RULES)
    errors = marker_errors(markers, body.truth)
    assert np.all(np.isfinite(errors))
    # SOM nodes are 0.05-0.1 of stature apart: coarse, but on the right joints
    assert np.median(errors) < 100.0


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


def test_marker_errors_and_table_in_mm():
    truth = MarkerSet.from_array(np.zeros((13, 3)), units="mm")
    shifted = MarkerSet.from_array(np.full((13, 3), 0.003), units="m")  # 3 mm per axis
    errors = marker_errors(shifted, truth)
    np.testing.assert_allclose(errors, 3.0 * np.sqrt(3))
    table = error_table([shifted, truth], [truth, truth])
    rows = {row["name"]: row for row in table["rows"]}
    assert rows["head"]["mean"] == pytest.approx(1.5 * np.sqrt(3))
    assert rows["head"]["max"] == pytest.approx(3.0 * np.sqrt(3))
    assert rows["all"]["n"] == 26 and rows["left_hip"]["thesis"] == "64–75"
    text = format_error_table(table, title="t")
    assert text.count("\n| ") == 15 and "| all | 26 |" in text
    with pytest.raises(InputError, match="equally many"):
        error_table([truth], [])


def test_voronoi_medial_axis_works_too(body):
    markers = estimate_markers(body.points, rng=0, skeleton="voronoi", **BODY_HEIGHTS)
    errors = marker_errors(markers, body.truth)
    assert np.all(errors < 40.0), dict(zip(MARKER_NAMES, errors.round(1)))


def test_default_heights_find_knees_and_hips_closer_than_the_thesis_heights(body):
    refined = marker_errors(estimate_markers(body.points, rng=0), body.truth)
    thesis_heights = {"knee_height": 0.25, "hip_height": 0.45, "hip_rule": "ankle_knee"}
    thesis = marker_errors(estimate_markers(body.points, rng=0, **thesis_heights), body.truth)
    legs = [MARKER_NAMES.index(f"{s}_{j}") for s in ("left", "right") for j in ("hip", "knee")]
    assert np.all(refined[legs] < 25.0), dict(zip(MARKER_NAMES, refined.round(1)))
    assert refined[legs].mean() < thesis[legs].mean() / 2


def test_shoulders_from_the_shoulders_width(body):
    markers = estimate_markers(body.points, rng=0, shoulder_rule="width", **BODY_HEIGHTS)
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, body.truth)))
    assert errors["left_shoulder"] < 30.0 and errors["right_shoulder"] < 30.0


def test_arms_against_the_torso_still_give_shoulders():
    body = make_body(N_POINTS, arm_abduction=4.0, rng=6)  # arms merge with the torso
    markers = estimate_markers(body.points, rng=0, **BODY_HEIGHTS)
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, body.truth)))
    assert np.all(np.isfinite(markers.to_array()))
    for side in ("left", "right"):
        # found from the silhouette's width, not invented
        assert not markers.flags[f"{side}_shoulder"] and errors[f"{side}_shoulder"] < 40.0
        assert FLAG_INFERRED in markers.flags[f"{side}_wrist"]




def test_a_sample_scan_against_its_landmark_truth():
    from geomark.io import read_scan

    scan = read_scan(SAMPLES / "subject_001.ply")
    data = json.loads((SAMPLES / "subject_001.json").read_text())
    truth = MarkerSet.from_dict(data["truth"])
    markers = estimate_markers(scan, rng=0)
    errors = marker_errors(markers, truth)
    assert markers.scan == "subject_001.ply" and not any(markers.flags.values())
    assert np.all(errors < 60.0), dict(zip(MARKER_NAMES, errors.round(1)))
    assert errors.mean() < 30.0


def test_a_noisy_sample_scan_with_outliers_keeps_its_silhouette_and_legs():
    from geomark.io import read_scan

    rng = np.random.default_rng(11)
    points = read_scan(SAMPLES / "subject_003.ply").points
    truth = MarkerSet.from_dict(json.loads((SAMPLES / "subject_003.json").read_text())["truth"])
    lo, hi = points.min(axis=0) - 100.0, points.max(axis=0) + 100.0
    strays = rng.uniform(lo, hi, (len(points) // 100, 3))
    noisy = np.concatenate([points + rng.normal(scale=3.0, size=points.shape), strays])
    _, clean = estimate_markers(points, rng=0, return_stages=True)
    markers, stages = estimate_markers(noisy, rng=0, return_stages=True)
    # the outlier filter keeps strays from pulling the hull away from the body
    assert stages["prepared"].removed["outliers"] > 0.85 * len(strays)
    changed = stages["hull"].symmetric_difference(clean["hull"]).area / clean["hull"].area
    assert changed < 0.12
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, truth)))
    # no worse than the thesis' mean errors on clean CAESAR scans (Table 9:
    # hips 64–75 mm); the arms are left out: noise can close the gap between
    # a near-vertical arm and the torso, a known weakness of the labelling
    for name in (
        "head",
        "left_hip",
        "right_hip",
        "left_knee",
        "right_knee",
        "left_ankle",
        "right_ankle",
    ):
        assert errors[name] < 75.0, (name, errors[name])


def test_an_arm_bridged_to_the_torso_takes_the_mirrored_shoulder():
    # in this noise realisation the gap under subject_003's left arm closes:
    # the arm's skeleton is only its forearm, and the climb to the shoulder
    # starts outside the body; the shoulder then mirrors the right one
    from geomark.io import read_scan

    rng = np.random.default_rng(11)
    points = read_scan(SAMPLES / "subject_003.ply").points
    truth = MarkerSet.from_dict(json.loads((SAMPLES / "subject_003.json").read_text())["truth"])
    lo, hi = points.min(axis=0) - 100.0, points.max(axis=0) + 100.0
    noisy = points + rng.normal(scale=3.0, size=points.shape)
    noisy = np.concatenate([noisy, rng.uniform(lo, hi, (len(points) // 100, 3))])
    markers, stages = estimate_markers(noisy, rng=0, return_stages=True)
    assert stages["parts"]["left_arm"][:, 0].max() < 0.6  # the bridged arm
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, truth)))
    for joint in ("shoulder", "elbow", "wrist"):
        assert errors[f"left_{joint}"] < 75.0, (joint, errors[f"left_{joint}"])


def test_function_and_estimator_share_their_defaults():
    import inspect

    from geomark.estimate import maier2011

    defaults = {
        name: p.default
        for name, p in inspect.signature(maier2011).parameters.items()
        if p.default is not inspect.Parameter.empty
    }
    params = Maier2011().get_params()
    params["rng"] = params.pop("random_state")
    assert defaults == params
