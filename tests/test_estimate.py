"""The estimators, the method registry and the pipeline end to end (geomark.estimate)."""

import json

import numpy as np
import pytest
from generic import SAMPLES
from sklearn.base import clone
from sklearn.cluster import KMeans

import geomark as gm
from geomark.errors import GeomarkError, InputError, NotAHumanScanError
from geomark.estimate import (
    DEFAULT_METHOD,
    METHODS,
    Maier2011,
    Method,
    estimate_markers,
    register_method,
)
from geomark.evaluate import marker_errors
from geomark.io import Scan, read_scan
from geomark.label import GEOMARK_RULES, THESIS_RULES, LabelRules
from geomark.markers import FLAG_INFERRED, MARKER_NAMES, MarkerSet
from geomark.synth.procedural import make_body

N_POINTS = 30_000
KNEE, HIP = MARKER_NAMES.index("left_knee"), MARKER_NAMES.index("left_hip")


def own_heights(body):
    """The body's own knee and hip heights, as fractions of its stature."""
    z = body.truth.to_array()[:, 2] / body.truth.frame["stature"]
    return {"knee_height": float(z[KNEE]), "hip_height": float(z[HIP])}


@pytest.fixture(scope="module")
def body():
    return make_body(N_POINTS, rng=11)


@pytest.fixture(scope="module")
def estimate(body):
    return estimate_markers(
        body.points, rng=0, return_stages=True, **own_heights(body), method="skeleton"
    )


def test_markers_close_to_the_known_joints(body, estimate):
    markers, _ = estimate
    errors = marker_errors(markers, body.truth)
    assert errors.shape == (13,)
    assert np.all(errors < 50.0), dict(zip(MARKER_NAMES, errors.round(1)))
    assert errors.mean() < 30.0
    assert not any(markers.flags.values())


def test_thesis_heights_place_knees_and_hips_at_its_heights(body):
    markers = estimate_markers(
        body.points, rng=0, knee_height=0.25, hip_height=0.45, method="skeleton"
    )
    z = body.truth.to_array()[:, 2]
    # thesis §3.3.4 searches knees at 0.25 and hips at 0.45 of stature; this
    # body (an ANSUR II adult) has them higher: so they are that much too low
    for side in ("left", "right"):
        for joint, searched in (("knee", 0.25), ("hip", 0.45)):
            i = MARKER_NAMES.index(f"{side}_{joint}")
            below = z[i] - markers.to_array()[i, 2]
            assert below == pytest.approx(z[i] - searched * body.stature, abs=15.0)


def test_markerset_fields_and_stages(body, estimate):
    markers, stages = estimate
    assert isinstance(markers, MarkerSet) and stages.markers is markers
    assert markers.method == "skeleton" and markers.units == "mm"
    assert markers.seconds > 0
    assert set(stages.prepared.frame.to_dict()) <= set(markers.frame)
    assert set(stages.seconds) == {
        "preprocess",
        "project",
        "hull",
        "skeleton",
        "segment",
        "label",
        "lift",
        "check",
    }
    # the anatomy checks' flags are the marker set's implausible ones
    for name, flags in stages.checks.items():
        assert set(flags) == {f for f in markers.flags[name] if f.startswith("implausible:")}
    assert stages.segmentation.centres.shape == (22, 2)
    assert stages.segmentation.links.tolist()[:2] == [[0, 1], [1, 2]]
    assert stages.markers2d.shape == (13, 2)
    # the normalised space: feet at 0, head at 1
    assert stages.points2d[:, 0].min() == pytest.approx(0.0, abs=1e-9)
    assert stages.points2d[:, 0].max() == pytest.approx(1.0)
    with pytest.raises(AttributeError):
        stages.markers = None  # frozen


def test_an_estimate_carries_stature_floor_and_scan_name(body):
    markers = estimate_markers(Scan(body.points, name="body.ply", units="mm"), rng=0)
    assert markers.scan == "body.ply"
    assert markers.frame["stature"] == pytest.approx(body.stature, abs=2.0)
    assert markers.frame["floor"] == pytest.approx(0.0, abs=1.0)
    (row,) = gm.segment_features([markers])
    features = dict(zip(gm.FEATURE_NAMES, row))
    assert features["height"] == pytest.approx(body.stature, abs=2.0)
    assert features["hip_height"] == pytest.approx(body.truth["left_hip"][2], abs=40.0)
    again = MarkerSet.from_json(markers.to_json())
    assert again.frame["stature"] == markers.frame["stature"]
    np.testing.assert_array_equal(gm.segment_features(again), gm.segment_features(markers))


def test_stature_and_floor_are_in_the_scans_units():
    body = make_body(N_POINTS, rng=3, units="m")
    lifted = body.points + [0.0, 0.0, 0.9]  # standing 0.9 m above the origin
    markers = estimate_markers(lifted, rng=0)
    assert markers.units == "m"
    assert markers.frame["stature"] == pytest.approx(body.stature / 1000, abs=0.002)
    assert markers.frame["floor"] == pytest.approx(0.9, abs=0.002)
    hip_height = gm.segment_features(markers)[0, gm.FEATURE_NAMES.index("hip_height")]
    assert hip_height == pytest.approx(1000 * body.truth["left_hip"][2], abs=40.0)


def test_same_seed_same_markers_and_runs_are_averaged(body):
    a, stages = estimate_markers(
        body.points, rng=5, n_runs=3, return_stages=True, method="skeleton"
    )
    b = estimate_markers(body.points, rng=5, n_runs=3, method="skeleton")
    np.testing.assert_array_equal(a.to_array(), b.to_array())
    assert len(stages.runs) == 3
    np.testing.assert_allclose(stages.markers2d, stages.run_markers2d.mean(axis=0))


def test_estimator_class_and_registry(body):
    est = Maier2011(n_nodes=20, n_runs=2, random_state=0)
    assert est.get_params()["n_nodes"] == 20 and est.get_params()["alpha"] == 0.025
    assert est.get_params()["rules"] == "thesis"  # stored unchanged
    assert clone(est).get_params() == est.get_params()
    assert est.fit(body.points) is est
    assert est.markers_.to_array().shape == (13, 3)
    assert est.stages_.segmentation.centres.shape == (20, 2)
    assert est.markers_.method == "maier2011"
    thesis, skeleton = METHODS["maier2011"], METHODS["skeleton"]
    assert isinstance(thesis, Method) and thesis.estimator is skeleton.estimator is Maier2011
    assert dict(thesis.params) == {} and "\n" not in thesis.description
    assert skeleton.params["rules"] == GEOMARK_RULES and skeleton.params["n_runs"] == 1
    assert DEFAULT_METHOD == "geomark"
    assert estimate_markers(body.points, rng=0).method == "geomark"


def test_register_a_method(body):
    try:
        added = register_method(
            "test-coarse", Maier2011, {"n_nodes": 12}, description="a coarse SOM, for a test"
        )
        assert METHODS["test-coarse"] is added
        markers, stages = estimate_markers(
            body.points, method="test-coarse", rng=0, return_stages=True
        )
        assert markers.method == "test-coarse"
        assert stages.segmentation.centres.shape == (12, 2)
        with pytest.raises(InputError, match="new method name"):
            register_method("test-coarse", Maier2011, description="again")
    finally:
        METHODS.pop("test-coarse", None)
    with pytest.raises(InputError, match="MarkerEstimator"):
        register_method("test-bad", KMeans, description="not an estimator of markers")
    with pytest.raises(InputError, match="one-line"):
        register_method("test-bad", Maier2011, description="two\nlines")
    with pytest.raises(InputError, match="bogus"):
        register_method("test-bad", Maier2011, {"bogus": 1}, description="bad preset")
    assert "test-bad" not in METHODS


@pytest.mark.parametrize(
    "params, message",
    [
        ({"method": "nope"}, "expected method one of"),
        ({"method": ["maier2011"]}, "expected method one of"),
        ({"rng": -1}, "non-negative"),
        ({"rng": "seed"}, "expected rng"),
        ({"no_such_parameter": 1}, "no_such_parameter"),
        ({"som_params": {"bogus": 1}}, "som_params"),
        ({"som_params": [1]}, "som_params as a dict"),
        ({"preprocess_params": {"bogus": 1}}, "preprocess_params"),
        ({"segmenter": KMeans(n_clusters=22), "som_params": {"n_iter": 10}}, "default SOM"),
        ({"knee_height": 2.0}, r"knee_height in \(0, 1\), got 2.0"),
        ({"hip_height": float("nan")}, "hip_height"),
        ({"hip_rule": "feet"}, "hip_rule one of"),
        ({"arm_extension": -0.1}, "arm_extension"),
        ({"rules": "mine"}, "expected rules"),
        ({"depth_radius": -1}, r"depth_radius in \(0, 1\], got -1"),
        ({"alpha": 0}, "alpha"),
        ({"alpha": "big"}, "alpha"),
        ({"hull_decimate": 0.1}, "hull_decimate"),
        ({"skeleton": "medial"}, "skeleton one of"),
        ({"skeleton_spacing": -0.01}, "skeleton_spacing"),
        ({"n_runs": 0}, "n_runs"),
        ({"n_nodes": 0}, "n_nodes"),
    ],
    ids=lambda v: str(v)[:40] if isinstance(v, dict) else None,
)
def test_bad_parameters_are_one_line_input_errors(body, params, message):
    params = {"rng": 0, "method": "skeleton"} | params
    with pytest.raises(InputError, match=message) as info:
        estimate_markers(body.points[::6], **params)
    assert "\n" not in str(info.value)


def test_complex_coordinates_are_refused(body):
    with pytest.raises(GeomarkError, match="complex"):
        estimate_markers(body.points + 0j, rng=0)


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
    markers = estimate_markers(body.points, rng=0, **own_heights(body), method="skeleton")
    assert markers.units == body.truth.units
    errors = marker_errors(markers, body.truth)
    assert np.all(np.isfinite(markers.to_array()))
    assert np.all(errors < 60.0), dict(zip(MARKER_NAMES, errors.round(1)))


def test_missing_forearm_is_inferred_and_flagged():
    body = make_body(N_POINTS, rng=4, missing=("left_forearm",))
    markers = estimate_markers(body.points, rng=0, **own_heights(body), method="skeleton")
    assert FLAG_INFERRED in markers.flags["left_wrist"]
    assert FLAG_INFERRED not in markers.flags["right_wrist"]
    assert not markers.flags["left_shoulder"]
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, body.truth)))
    # mirrored from the right wrist of a symmetric body
    assert errors["left_wrist"] < 60.0 and errors["left_shoulder"] < 40.0


def test_not_a_human_scan():
    rng = np.random.default_rng(0)
    cube = rng.uniform(0, 1700, (20_000, 3))
    with pytest.raises(NotAHumanScanError):
        estimate_markers(cube, rng=0)
    # a pole is tall and thin like a body, but has no arms and only one "leg"
    angle = rng.uniform(0, 2 * np.pi, 20_000)
    pole = np.column_stack([100 * np.cos(angle), 100 * np.sin(angle), rng.uniform(0, 1700, 20_000)])
    with pytest.raises(NotAHumanScanError):
        estimate_markers(pole, rng=0)


def test_legs_together_are_inferred_not_invented():
    body = make_body(N_POINTS, leg_spread=0.045, rng=1)  # ankles touching: one "leg"
    markers = estimate_markers(body.points, rng=0, method="skeleton")
    inferred = [name for name in MARKER_NAMES if FLAG_INFERRED in markers.flags[name]]
    assert inferred and all(name.endswith(("hip", "knee", "ankle")) for name in inferred)
    assert np.all(np.isfinite(markers.to_array()))


def test_maier2011_reads_the_som_so_its_seed_matters_and_its_runs_are_averaged(body):
    markers, stages = estimate_markers(body.points, method="maier2011", rng=0, return_stages=True)
    errors = marker_errors(markers, body.truth)
    assert np.all(np.isfinite(errors))
    # SOM nodes are 0.05-0.1 of stature apart: coarse, but on the right joints
    assert np.median(errors) < 60.0, dict(zip(MARKER_NAMES, errors.round(1)))
    # ten runs, each fitted to 20 000 of the points, averaged
    assert len(stages.runs) == 10
    np.testing.assert_allclose(stages.markers2d, stages.run_markers2d.mean(axis=0))
    runs = stages.run_markers2d
    assert np.ptp(runs, axis=0).max() > 0  # the runs differ: the nodes place the markers
    other = estimate_markers(body.points, method="maier2011", rng=1)
    assert np.abs(other.to_array() - markers.to_array()).max() > 0.1
    again = estimate_markers(body.points, method="maier2011", rng=0)
    np.testing.assert_array_equal(again.to_array(), markers.to_array())
    # the thesis' rules by name on the default estimator are the same method
    by_rules = estimate_markers(body.points, rng=0, method="skeleton", rules=THESIS_RULES,
                                n_runs=10, fit_sample=20_000)  # fmt: skip
    np.testing.assert_array_equal(by_rules.to_array(), markers.to_array())


def test_voronoi_medial_axis_works_too(body):
    markers = estimate_markers(
        body.points, rng=0, skeleton="voronoi", **own_heights(body), method="skeleton"
    )
    errors = marker_errors(markers, body.truth)
    assert np.all(errors < 50.0), dict(zip(MARKER_NAMES, errors.round(1)))


def test_default_heights_find_knees_and_hips_closer_than_the_thesis_heights(body):
    refined = marker_errors(estimate_markers(body.points, rng=0, method="skeleton"), body.truth)
    thesis_heights = {"knee_height": 0.25, "hip_height": 0.45, "hip_rule": "ankle_knee"}
    thesis = marker_errors(
        estimate_markers(body.points, rng=0, **thesis_heights, method="skeleton"), body.truth
    )
    legs = [MARKER_NAMES.index(f"{s}_{j}") for s in ("left", "right") for j in ("hip", "knee")]
    assert np.all(refined[legs] < 50.0), dict(zip(MARKER_NAMES, refined.round(1)))
    assert refined[legs].mean() < thesis[legs].mean() / 2


def test_shoulders_from_the_shoulders_width(body):
    rules = LabelRules(shoulder_rule="width", **own_heights(body))
    markers = estimate_markers(body.points, rng=0, rules=rules, method="skeleton")
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, body.truth)))
    assert errors["left_shoulder"] < 40.0 and errors["right_shoulder"] < 40.0


def test_arms_against_the_torso_still_give_shoulders():
    body = make_body(N_POINTS, arm_abduction=4.0, rng=6)  # arms merge with the torso
    markers = estimate_markers(body.points, rng=0, **own_heights(body), method="skeleton")
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, body.truth)))
    assert np.all(np.isfinite(markers.to_array()))
    for side in ("left", "right"):
        # found from the silhouette's width, not invented (the anatomy checks
        # may still doubt the arm's lengths, the elbows being inferred)
        assert FLAG_INFERRED not in markers.flags[f"{side}_shoulder"]
        assert errors[f"{side}_shoulder"] < 50.0
        assert FLAG_INFERRED in markers.flags[f"{side}_wrist"]


def test_a_sample_scan_against_its_landmark_truth():
    scan = read_scan(SAMPLES / "subject_001.ply")
    data = json.loads((SAMPLES / "subject_001.json").read_text())
    truth = MarkerSet.from_dict(data["truth"])
    markers = estimate_markers(scan, rng=0, method="skeleton")
    errors = marker_errors(markers, truth)
    assert markers.scan == "subject_001.ply" and not any(markers.flags.values())
    assert np.all(errors < 60.0), dict(zip(MARKER_NAMES, errors.round(1)))
    assert errors.mean() < 30.0


def _noisy_subject_003():
    rng = np.random.default_rng(11)
    points = read_scan(SAMPLES / "subject_003.ply").points
    truth = MarkerSet.from_dict(json.loads((SAMPLES / "subject_003.json").read_text())["truth"])
    lo, hi = points.min(axis=0) - 100.0, points.max(axis=0) + 100.0
    noisy = points + rng.normal(scale=3.0, size=points.shape)
    strays = rng.uniform(lo, hi, (len(points) // 100, 3))
    return points, np.concatenate([noisy, strays]), len(strays), truth


def test_a_noisy_sample_scan_with_outliers_keeps_its_silhouette_and_legs():
    points, noisy, n_strays, truth = _noisy_subject_003()
    _, clean = estimate_markers(points, rng=0, return_stages=True, method="skeleton")
    markers, stages = estimate_markers(noisy, rng=0, return_stages=True, method="skeleton")
    # the outlier filter keeps strays from pulling the hull away from the body
    assert stages.prepared.removed["outliers"] > 0.85 * n_strays
    hull, clean_hull = stages.hull.polygon, clean.hull.polygon
    assert hull.symmetric_difference(clean_hull).area / clean_hull.area < 0.12
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, truth)))
    # no worse than the thesis' mean errors on clean CAESAR scans (Table 9:
    # hips 64–75 mm); the arms are left out: noise can close the gap between
    # a near-vertical arm and the torso, a known weakness of the labelling
    for name in ("head", "left_hip", "right_hip", "left_knee", "right_knee"):
        assert errors[name] < 75.0, (name, errors[name])
    assert errors["left_ankle"] < 75.0 and errors["right_ankle"] < 75.0
    # in this noise realisation the gap under the left arm closes: the arm's
    # skeleton is only its forearm, and the climb to the shoulder starts
    # outside the body; the shoulder then mirrors the right one
    assert stages.parts["left_arm"][:, 0].max() < 0.6
    for joint in ("shoulder", "elbow", "wrist"):
        assert errors[f"left_{joint}"] < 75.0, (joint, errors[f"left_{joint}"])
