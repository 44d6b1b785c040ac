"""geomark.synth: the ANSUR II fit, landmarks, scanners, determinism, files.

Needs the synth extra (torch, anny) and the ANSUR II table; the first test to
build a body also builds anny's cache (about a minute on a clean machine).
Tests that need ANSUR II fail, not skip, when it is absent.
"""

from __future__ import annotations

import dataclasses
import filecmp
import json

import anny  # noqa: F401  the synth extra, installed by `make test`: fail, don't skip, without it
import numpy as np
import pytest

import geomark.synth as synth
from geomark import ansur as ansur_module
from geomark.errors import InputError
from geomark.io import read_landmarks, read_scan
from geomark.markers import MARKER_NAMES, MarkerSet
from geomark.synth import population
from geomark.truth import truth_markers


@pytest.fixture(scope="module")
def ansur():
    return synth.load_ansur()


@pytest.fixture(scope="module")
def subjects(ansur):
    """A man and a woman, fully built (mesh, landmarks)."""
    return [
        synth.make_subject(11, site="north_america", male=True, ansur=ansur),
        synth.make_subject(12, site="netherlands", male=False, ansur=ansur),
    ]


@pytest.fixture(scope="module")
def fitted_population(ansur):
    """80 fitted people (landmarks only): residuals, distributions, LDA."""
    return population.population_features(80, 3, ansur=ansur)


@pytest.fixture(scope="module")
def scans(subjects):
    man = subjects[0]
    return {
        "plain": synth.make_scan(man, rng=0),
        "exact": synth.make_scan(man, rng=0, noise=0.0, dropout=0.0, patches=0),
        "noisy": synth.make_scan(man, rng=0, noise=2.0, dropout=0.0, patches=0),
        "platform": synth.make_scan(man, rng=0, platform=True, apply_offset=True),
        "flash": synth.make_scan(man, rng=0, scanner="flash"),
    }


# --- ANSUR II and the population fit ----------------------------------------


def test_ansur_table_is_the_public_release(ansur):
    assert ansur.male.sum() == 4082 and (~ansur.male).sum() == 1986
    # weightkg is in tenths of a kilogram: men average about 85 kg.
    assert 80 < ansur.columns["mass"][ansur.male].mean() < 90


def test_ansur_protocol_lda_matches_the_issue(ansur):
    # The issue quotes 96.7 % for 12-feature LDA on ANSUR II.
    accuracy = synth.lda_accuracy(ansur.protocol_features(), ansur.male, cv=None)
    assert 0.955 < accuracy < 0.98


def test_missing_ansur_fails_loudly(tmp_path):
    with pytest.raises(InputError, match="ANSUR II"):
        ansur_module.load_ansur(tmp_path)


def test_fit_residuals_are_a_few_mm(fitted_population):
    residuals = np.abs(fitted_population[3].residuals)
    lengths, mass = residuals[:, :-1], residuals[:, -1]
    assert np.median(lengths) < 1.0
    assert np.all(np.percentile(lengths, 80, axis=0) < 5.0)
    assert np.median(mass) < 2.0


def test_fitted_bodies_keep_ansur_distributions(fitted_population):
    features, ansur_features, male, _ = fitted_population
    # Stature is fitted: same per-gender means and spreads as the people.
    for group in (male, ~male):
        assert abs(features[group, 11].mean() - ansur_features[group, 11].mean()) < 3.0
        assert abs(features[group, 11].std() - ansur_features[group, 11].std()) < 3.0
    # Lengths measured differently (joint centres vs ANSUR landmarks) still
    # follow the people's own: strongly correlated, men longer than women.
    for j in (0, 2, 4, 6, 8, 10):
        assert np.corrcoef(features[:, j], ansur_features[:, j])[0, 1] > 0.9
        assert features[male, j].mean() > features[~male, j].mean()


def test_lda_on_synthetic_truth_is_within_two_points_of_ansur(fitted_population, ansur):
    features, ansur_features, male, _ = fitted_population
    synthetic = synth.lda_accuracy(features, male, cv=None)
    same_people = synth.lda_accuracy(ansur_features, male, cv=None)
    assert abs(synthetic - same_people) <= 0.02 + 1e-9
    # and not trivially separable, as phenotype sampling alone would be
    assert synthetic < 1.0


def test_sites_shift_stature_in_thesis_order(ansur):
    rng = np.random.default_rng(0)
    means = {}
    for site in synth.SITES:
        people = [synth.draw_person(rng, site=site, male=True, ansur=ansur) for _ in range(400)]
        means[site] = np.mean([p.measures["stature"] for p in people])
    assert means["netherlands"] > means["north_america"] > means["italy"]
    assert means["netherlands"] - means["north_america"] > 25


# --- landmarks and truth markers --------------------------------------------


def _occupied(subject, points):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(subject.body.vertices.astype(np.float32)),
        o3d.core.Tensor(subject.body.faces.astype(np.uint32)),
    )
    query = o3d.core.Tensor(np.asarray(points, dtype=np.float32))
    return scene.compute_occupancy(query, nsamples=5).numpy() > 0.5


@pytest.mark.parametrize("index", [0, 1])
def test_landmarks_straddle_their_joints(subjects, index):
    subject = subjects[index]
    lm, joints = subject.landmarks, subject.body.joints
    for side, prefix, sign in (("left", "Lt.", 1.0), ("right", "Rt.", -1.0)):
        for joint, lateral, medial in (
            ("ankle", "Lateral Malleolus", "Medial Malleolus"),
            ("knee", "Femoral Lateral Epicn", "Femoral Medial Epicn"),
            ("elbow", "Humeral Lateral Epicn", "Humeral Medial Epicn"),
        ):
            centre = joints[f"{side}_{joint}"]
            outer, inner = lm[f"{prefix} {lateral}"], lm[f"{prefix} {medial}"]
            assert sign * (outer[0] - centre[0]) > 10.0, (side, joint)
            assert sign * (inner[0] - centre[0]) < -10.0, (side, joint)
            assert np.linalg.norm((outer + inner) / 2 - centre) < 40.0, (side, joint)
        # palms in: the radius (thumb side) is in front of the ulna
        assert lm[f"{prefix} Radial Styloid"][1] < lm[f"{prefix} Ulnar Styloid"][1] - 10.0
        assert lm[f"{prefix} Acromion"][2] > joints[f"{side}_shoulder"][2]
    # the lateral malleolus sits lower than the medial one
    assert lm["Lt. Lateral Malleolus"][2] < lm["Lt. Medial Malleolus"][2]


@pytest.mark.parametrize("index", [0, 1])
def test_truth_markers_are_inside_the_body(subjects, index):
    subject = subjects[index]
    truth = subject.truth()
    assert _occupied(subject, truth.to_array()).all()
    lm = subject.landmarks
    for side, prefix, sign in (("left", "Lt.", 1.0), ("right", "Rt.", -1.0)):
        hip = truth[f"{side}_hip"]
        # inside the pelvis: below the ASIS, above the crotch, inside the ASIS
        assert hip[2] < lm[f"{prefix} ASIS"][2]
        assert hip[2] > subject.body.joints[f"{side}_knee"][2] + 200
        assert 0 < sign * hip[0] < sign * lm[f"{prefix} ASIS"][0]
        assert np.linalg.norm(hip - subject.body.joints[f"{side}_hip"]) < 110
    assert truth["left_hip"][0] > truth["right_hip"][0]


def test_pose_is_the_caesar_standing_pose(subjects):
    for subject in subjects:
        j, pose = subject.body.joints, subject.pose
        feet = np.linalg.norm(j["left_ankle"][:2] - j["right_ankle"][:2])
        assert 190 < feet < 410
        for side, sign in (("left", 1.0), ("right", -1.0)):
            arm = j[f"{side}_wrist"] - j[f"{side}_shoulder"]
            angle = np.degrees(np.arctan2(sign * arm[0], -arm[2]))
            assert 13 < angle < 37
            # a straight arm: elbow close to the shoulder-wrist line
            u = arm / np.linalg.norm(arm)
            e = j[f"{side}_elbow"] - j[f"{side}_shoulder"]
            assert np.linalg.norm(e - (e @ u) * u) < 25
        assert 15 <= pose.arm_abduction[0] <= 35


# --- perturbed poses and heavy bodies (issue 7) ------------------------------


@pytest.fixture(scope="module")
def posed(subjects):
    """The man of ``subjects`` in one pose per perturbation, and in the reference pose."""
    from geomark.synth.body import Pose

    man = subjects[0]
    poses = {
        "reference": Pose(),
        "raised_arms": Pose(arm_abduction=(55.0, 40.0)),
        "bent_elbows": Pose(elbow_flexion=(50.0, 20.0)),
        "legs_together": Pose(feet_apart=110.0),
        "shrug": Pose(shoulder_elevation=(10.0, 0.0)),
        "head_tilt": Pose(head_tilt=20.0),
        "head_turn": Pose(head_turn=30.0),
        "lean": Pose(lean=4.0),
    }
    return {
        name: synth.make_body(man.phenotype, man.local_changes, pose)
        for name, pose in poses.items()
    }


def _angle(u, v):
    return np.degrees(np.arccos(u @ v / np.linalg.norm(u) / np.linalg.norm(v)))


def test_raised_arms_and_bent_elbows_measured_from_the_joints(posed):
    for name, expected in (("raised_arms", (55.0, 40.0)), ("reference", (25.0, 25.0))):
        j = posed[name].joints
        for k, (side, sign) in enumerate((("left", 1.0), ("right", -1.0))):
            arm = j[f"{side}_wrist"] - j[f"{side}_shoulder"]
            angle = np.degrees(np.arctan2(sign * arm[0], -arm[2]))
            assert abs(angle - expected[k]) < 2.0, (name, side, angle)
    j = posed["bent_elbows"].joints
    for side, expected in (("left", 50.0), ("right", 20.0)):
        upper = j[f"{side}_elbow"] - j[f"{side}_shoulder"]
        fore = j[f"{side}_wrist"] - j[f"{side}_elbow"]
        assert abs(_angle(upper, fore) - expected) < 1.0, side
        # the forearm bends forwards (towards -y), the upper arm stays put
        assert fore[1] < -0.25 * np.linalg.norm(fore)
        np.testing.assert_allclose(j[f"{side}_elbow"], posed["reference"].joints[f"{side}_elbow"])


def test_legs_together_put_the_thighs_in_contact(posed):
    import types

    body = posed["legs_together"]
    j = body.joints
    assert abs(np.linalg.norm(j["left_ankle"][:2] - j["right_ankle"][:2]) - 110.0) < 3.0
    # at mid-thigh both thighs reach within 20 mm of the midline (their inner
    # surfaces meet), not so with the feet 300 mm apart
    mid_thigh = (j["left_hip"] + j["left_knee"]) / 2 * np.array([0.0, 1.0, 1.0])
    near_midline = mid_thigh + np.array([[-20.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    for name, together in (("legs_together", True), ("reference", False)):
        owner = types.SimpleNamespace(body=posed[name])
        assert (_occupied(owner, near_midline) == together).all(), name


def test_shrug_raises_one_shoulder_and_keeps_the_arm_direction(posed):
    ref, shrug = posed["reference"].joints, posed["shrug"].joints
    assert shrug["left_shoulder"][2] - ref["left_shoulder"][2] > 15.0
    np.testing.assert_allclose(shrug["right_shoulder"], ref["right_shoulder"], atol=1e-6)
    for joints in (ref, shrug):
        joints["arm"] = joints["left_wrist"] - joints["left_shoulder"]
    np.testing.assert_allclose(shrug["arm"], ref["arm"], atol=1e-6)


def test_head_tilt_turn_and_lean(posed):
    ref = posed["reference"].joints
    tilt, turn, lean = (posed[name].joints for name in ("head_tilt", "head_turn", "lean"))
    # tilt: the head moves to the subject's left, the neck's base stays
    assert tilt["head"][0] - ref["head"][0] > 15.0
    np.testing.assert_allclose(tilt["neck02"], ref["neck02"], atol=1e-6)
    # turn: the line between the eyes turns 30 degrees about the vertical
    for joints in (ref, turn):
        joints["eyes"] = joints["eye.L"] - joints["eye.R"]
    yaw = np.degrees(np.arctan2(turn["eyes"][1], turn["eyes"][0]))
    yaw -= np.degrees(np.arctan2(ref["eyes"][1], ref["eyes"][0]))
    assert abs(yaw - 30.0) < 1.0
    # lean: everything above the pelvis leans left (the shoulders tilt), the legs stay
    assert lean["neck01"][0] - ref["neck01"][0] > 20.0
    assert lean["left_shoulder"][2] < lean["right_shoulder"][2] - 20.0
    np.testing.assert_allclose(lean["left_knee"], ref["left_knee"], atol=1e-6)


def test_sample_pose_ranges():
    from geomark.synth.body import POSE_RANGES, Pose

    # the CAESAR pose draws as before: no perturbation, none written to JSON
    caesar = synth.sample_pose(5)
    assert caesar == synth.sample_pose(5, "caesar")
    assert set(caesar.to_dict()) == {"feet_apart", "arm_abduction", "elbow_flexion", "yaw"}
    assert "head_tilt" in Pose(head_tilt=5.0).to_dict()
    rng = np.random.default_rng(0)
    poses = [synth.sample_pose(rng, "wider") for _ in range(200)]
    spec = POSE_RANGES["wider"]
    together = np.array([p.feet_apart < 200 for p in poses])
    raised = np.array([np.mean(p.arm_abduction) > 36 for p in poses])
    tilted = np.array([p.head_tilt != 0 for p in poses])
    for share in (together, raised, tilted):
        assert 0.35 < share.mean() < 0.65
    assert min(p.feet_apart for p in poses) >= spec["feet_apart"][0]
    assert max(max(p.elbow_flexion) for p in poses) <= spec["elbow_flexion"][1]
    assert max(abs(p.head_turn) for p in poses) <= spec["head_turn"]
    with pytest.raises(InputError, match="pose_range"):
        synth.sample_pose(0, "yoga")


def _volume(body):
    tri = body.vertices[body.faces]
    return abs(np.einsum("ij,ij->i", np.cross(tri[:, 0], tri[:, 1]), tri[:, 2]).sum()) / 6.0


def test_heavy_subject_is_the_same_person_heavier(subjects, ansur):
    man = subjects[0]
    heavy = synth.make_subject(11, site="north_america", male=True, ansur=ansur, heavy=1.0)
    assert heavy.ansur_subject_id == man.ansur_subject_id and heavy.pose == man.pose
    assert _volume(heavy.body) > 1.1 * _volume(man.body)

    # more belly: the waist's depth grows most, the stature hardly moves
    def waist_depth(subject):
        v = subject.body.vertices
        z = subject.body.joints["spine03"][2]
        band = v[(np.abs(v[:, 2] - z) < 15) & (np.abs(v[:, 0]) < 60)]
        return np.ptp(band[:, 1])

    assert waist_depth(heavy) > waist_depth(man) + 20.0
    assert abs(heavy.body.stature - man.body.stature) < 25.0
    with pytest.raises(InputError, match="heavy"):
        synth.make_subject(11, heavy=2.0)


# --- scanners ---------------------------------------------------------------


def _distance_to_mesh(subject, points):
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(subject.body.vertices.astype(np.float32)),
        o3d.core.Tensor(subject.body.faces.astype(np.uint32)),
    )
    return scene.compute_distance(o3d.core.Tensor(points.astype(np.float32))).numpy()


def test_wb4_point_count_and_frame(scans, subjects):
    points = scans["plain"].points
    assert 150_000 <= len(points) <= 300_000
    assert points[:, 2].min() > -1.0
    assert abs(points[:, 2].max() - subjects[0].body.stature) < 15


def test_wb4_occludes_soles_and_crown_but_sees_the_chest(scans, subjects):
    import trimesh
    from scipy.spatial import cKDTree

    subject = subjects[0]
    mesh = trimesh.Trimesh(subject.body.vertices, subject.body.faces, process=False)
    centre, normal = mesh.triangles_center, mesh.face_normals
    seen = cKDTree(scans["exact"].points).query(centre, distance_upper_bound=3.0)[0] < np.inf
    sole = (normal[:, 2] < -0.95) & (centre[:, 2] < 5.0)
    crown = (normal[:, 2] > 0.95) & (centre[:, 2] > subject.body.stature - 40)
    chest = (normal[:, 1] < -0.95) & (np.abs(centre[:, 0]) < 100) & (centre[:, 2] > 1100)
    assert sole.sum() > 20 and crown.sum() > 5 and chest.sum() > 100
    assert seen[chest].mean() > 0.8
    assert seen[sole].mean() < 0.5 * seen[chest].mean()
    assert seen[crown].mean() < 0.5 * seen[chest].mean()


def test_wb4_range_noise(scans, subjects):
    exact = _distance_to_mesh(subjects[0], scans["exact"].points)
    noisy = _distance_to_mesh(subjects[0], scans["noisy"].points)
    assert np.percentile(exact, 99) < 0.05
    assert 0.8 < np.sqrt(np.mean(noisy**2)) < 2.1


def test_dropouts_and_missing_regions(subjects):
    man = subjects[0]
    full = synth.make_scan(man, rng=1, dropout=0.0, patches=0)
    dropped = synth.make_scan(man, rng=1, dropout=0.1, patches=0, drop=("left_wrist",))
    assert 0.8 * len(full.points) < len(dropped.points) < 0.93 * len(full.points)
    near = np.linalg.norm(dropped.points - man.body.joints["left_wrist"], axis=1) < 100
    assert not near.any()


def test_platform_in_view_with_site_offset(scans, subjects):
    points = scans["platform"].points
    offset = synth.SITES[subjects[0].site]["scanner"]["platform_offset"]
    assert scans["platform"].settings["platform_offset"] == offset
    # the platform's sides reach below its top, which is the floor at -offset
    assert points[:, 2].min() < -offset - 40
    feet = points[np.abs(points[:, 2] + offset) < 60]
    assert np.ptp(feet[:, 0]) > 800  # platform wider than the stance


def test_flash_sees_the_front_only(scans):
    flash, whole = scans["flash"].points, scans["plain"].points
    assert len(flash) > 5000

    def torso(points):
        return points[(np.abs(points[:, 0]) < 100) & (points[:, 2] > 1000) & (points[:, 2] < 1400)]

    back = np.percentile(torso(whole)[:, 1], 99)
    front = np.percentile(torso(whole)[:, 1], 1)
    assert torso(flash)[:, 1].max() < back - 50
    assert torso(flash)[:, 1].min() < front + 10


def test_unknown_scanner_settings_are_rejected(subjects):
    with pytest.raises(ValueError, match="expected"):
        synth.make_scan(subjects[0], resolution=3)
    with pytest.raises(ValueError, match="expected scanner"):
        synth.make_scan(subjects[0], scanner="lidar")


# --- determinism and files --------------------------------------------------


def test_make_subject_is_deterministic(subjects, ansur):
    again = synth.make_subject(11, site="north_america", male=True, ansur=ansur)
    np.testing.assert_array_equal(again.body.vertices, subjects[0].body.vertices)
    assert again.ansur_subject_id == subjects[0].ansur_subject_id
    other = synth.make_subject(13, site="north_america", male=True, ansur=ansur)
    assert not np.array_equal(other.body.vertices, subjects[0].body.vertices)


def test_generate_population_same_for_any_jobs(tmp_path):
    serial = synth.generate_population(2, tmp_path / "a", seed=5, progress=False)
    parallel = synth.generate_population(2, tmp_path / "b", seed=5, n_jobs=2, progress=False)
    for a, b in zip(serial, parallel):
        for kind in ("ply", "lnd", "json"):
            assert filecmp.cmp(a[kind], b[kind], shallow=False), kind


def test_files_round_trip(subjects, scans, tmp_path):
    subject, scan = subjects[0], scans["platform"]
    paths = synth.write_subject(subject, scan, tmp_path, stem="s")
    read = read_scan(paths["ply"])
    np.testing.assert_allclose(read.points, scan.points, atol=1e-3)
    record = json.loads(paths["json"].read_text())
    truth_json = MarkerSet.from_dict(record["truth"])
    truth_lnd = truth_markers(read_landmarks(paths["lnd"]))
    np.testing.assert_allclose(truth_lnd.to_array(), truth_json.to_array(), atol=0.01)
    assert set(record["truth"]["markers"]) == set(MARKER_NAMES)
    assert record["gender"] == "male" and record["site"] == subject.site
    assert record["ansur_subject_id"] == subject.ansur_subject_id
    assert record["scanner"]["platform_offset"] == scan.settings["platform_offset"]
    # landmarks, markers and scan share the offset frame
    assert record["frame"]["floor"] == -scan.settings["platform_offset"]
    assert truth_json["left_ankle"][2] < -scan.settings["platform_offset"] + 150


def test_broad_shoulders_do_not_send_the_shoulders_to_the_head():
    # subject 26 of `geomark synth --seed 2026`: a muscular man whose steep arm
    # axes, followed up, leave the silhouette at the top of the head
    from geomark.estimate import estimate_markers
    from geomark.synth.generate import make_scan, make_subject

    subject_seq, scan_seq = np.random.SeedSequence(2026, spawn_key=(26,)).spawn(2)
    subject = make_subject(subject_seq, subject_id="synth_00026")
    scan = make_scan(subject, scanner="wb4", rng=np.random.default_rng(scan_seq))
    truth = truth_markers(subject.landmarks)
    markers = estimate_markers(scan.points, rng=0)
    for side in ("left", "right"):
        error = np.linalg.norm(markers[f"{side}_shoulder"] - truth[f"{side}_shoulder"])
        assert error < 60.0, (side, error)


# --- yardstick populations and degradations (issue 11) ------------------------


def test_caesar_pose_draws_are_unchanged():
    # values drawn by sample_pose before the yardstick spans existed
    pose = synth.sample_pose(0)
    assert pose.feet_apart == 253.95734275277405
    assert pose.arm_abduction == (28.198308923386925, 27.12726385680644)
    assert pose.elbow_flexion == (6.506161913602179, 7.302044618221774)
    assert pose.yaw == 1.9560000676952058
    assert synth.sample_pose(7).to_dict() == {
        "feet_apart": 379.4427601939151,
        "arm_abduction": [26.203060821740902, 24.97015285495079],
        "elbow_flexion": [2.4013302792898035, 6.988427563170095],
        "yaw": 0.09021540389615773,
    }
    caesar = synth.POPULATIONS["caesar"]
    assert caesar.default and caesar.seed == 0 and caesar.scanners == (("wb4", 1.0),)


@pytest.mark.parametrize("name", ["tune", "report"])
def test_span_poses_reach_the_real_scan_spans(name):
    from geomark.synth.body import SPAN_RANGES

    spec = SPAN_RANGES[name]
    poses = [synth.sample_pose(i, name) for i in range(400)]
    touch = np.array([p.touch for p in poses])
    assert abs(touch.mean() - spec["hang"]) < 0.07
    abduction = np.array([p.arm_abduction for p in poses])
    assert abduction[touch].max() <= spec["hang_abduction"][1]
    assert abduction[~touch].max() > 40.0 and np.percentile(abduction[~touch], 5) < 12.0
    flexion = np.array([p.elbow_flexion for p in poses])
    assert flexion[~touch].max() > 55.0 and flexion[~touch].min() < 3.0
    feet = np.array([p.feet_apart for p in poses])
    assert feet.min() < 120.0 and feet.max() > 430.0
    for field in ("head_tilt", "head_turn", "lean"):
        values = np.array([getattr(p, field) for p in poses])
        assert values.min() < -0.8 * spec[field] and values.max() > 0.8 * spec[field]
    assert np.array([p.protraction for p in poses]).max() > 0.9 * spec["protraction"][1]
    assert np.array([p.shoulder_elevation for p in poses]).max() > 9.0


def test_report_spans_are_wider_than_tune():
    from geomark.synth.body import SPAN_RANGES

    tune, report = SPAN_RANGES["tune"], SPAN_RANGES["report"]
    for key, value in tune.items():
        wide = report[key]
        if isinstance(value, tuple) and key != "hang_abduction":
            assert wide[0] <= value[0] and wide[1] > value[1], key
        elif not isinstance(value, tuple):
            assert wide >= value, key
    specs = synth.POPULATIONS
    assert specs["tune"].seed != specs["report"].seed
    assert {n for n, _ in specs["report"].scanners} == {"wb4", "flash"}


def test_protraction_brings_one_shoulder_forward(subjects):
    from geomark.synth.body import Pose

    man = subjects[0]
    ref = synth.make_body(man.phenotype, man.local_changes, Pose())
    fwd = synth.make_body(man.phenotype, man.local_changes, Pose(protraction=(15.0, 0.0)))
    moved = fwd.joints["left_shoulder"] - ref.joints["left_shoulder"]
    assert moved[1] < -15.0  # forwards is −y
    right = fwd.joints["right_shoulder"], ref.joints["right_shoulder"]
    np.testing.assert_allclose(*right, atol=1e-6)
    # the arm keeps its direction
    u, v = (b.joints["left_wrist"] - b.joints["left_shoulder"] for b in (ref, fwd))
    assert np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v)), u @ v)) < 0.5


@pytest.fixture(scope="module")
def tune_subject(tmp_path_factory):
    """Subject 0 of the "tune" population with seed 6 (its arms hang), written."""
    out = tmp_path_factory.mktemp("tune")
    paths = synth.generate_population(1, out, seed=6, population="tune", progress=False)
    return json.loads(paths[0]["json"].read_text())


def test_hanging_arms_touch_the_thighs(tune_subject):
    assert tune_subject["pose"]["touch"] is True
    assert max(tune_subject["yardstick"]["hand_thigh_gap"]) <= 5.0
    assert max(tune_subject["pose"]["arm_abduction"]) <= 8.0
    # resting on the thighs, not sunk into them
    assert 0.0 < max(tune_subject["yardstick"]["forearm_depth"]) <= 5.0


def test_tune_girths_move_to_the_ansur_persons(tune_subject, ansur):
    from geomark.synth.body import LOCAL_RANGE
    from geomark.synth.yardstick import GIRTHS

    record = tune_subject["yardstick"]
    assert record["population"] == "tune"
    row = np.flatnonzero(ansur.subject_id == tune_subject["ansur_subject_id"])[0]
    after = before = 0.0
    for name, (_, knob) in GIRTHS.items():
        assert record["ansur_girths"][name] == ansur.columns[name][row]
        miss = abs(record["girths"][name] - record["ansur_girths"][name])
        after += miss
        before += abs(record["fitted_girths"][name] - record["ansur_girths"][name])
        # matched within a few mm, unless anny's range stops the change
        at_bound = abs(tune_subject["local_changes"][knob]) >= LOCAL_RANGE - 1e-9
        assert miss < 20.0 or at_bound, name
    assert after < before
    assert tune_subject["scanner"]["scanner"] in ("wb4", "flash")


def test_tune_subject_is_deterministic(tune_subject, tmp_path):
    again = synth.generate_population(1, tmp_path, seed=6, population="tune", progress=False)
    assert json.loads(again[0]["json"].read_text()) == tune_subject


def test_unknown_population_is_rejected(tmp_path):
    with pytest.raises(InputError, match="expected population from"):
        synth.generate_population(1, tmp_path, population="casear", progress=False)
    with pytest.raises(InputError, match="expected pose_range from"):
        synth.sample_pose(0, "tuned")


def test_degrade_scan_noise_outliers_and_forearm():
    from geomark.synth.yardstick import degrade_scan

    rng = np.random.default_rng(1)
    points = rng.uniform(0.0, 1000.0, (20_000, 3))
    noisy = degrade_scan(points, 0, noise=3.0)
    assert abs((noisy - points).std() - 3.0) < 0.05
    np.testing.assert_array_equal(noisy, degrade_scan(points, 0, noise=3.0))
    assert not np.array_equal(noisy, degrade_scan(points, 1, noise=3.0))
    bad = degrade_scan(points, 0, outliers=0.01)
    changed = (bad != points).any(axis=1)
    assert changed.sum() == 200
    elbow, wrist = np.array([500.0, 500.0, 800.0]), np.array([500.0, 500.0, 500.0])
    cut = degrade_scan(points, 0, remove=(elbow, wrist), radius=60.0)
    # the kept points are exactly those farther than 60 mm from z 560..710 of the axis
    radial = np.linalg.norm(points[:, :2] - 500.0, axis=1)
    along = np.clip(points[:, 2], 560.0, 710.0)
    far = np.hypot(radial, points[:, 2] - along) >= 60.0
    np.testing.assert_array_equal(cut, points[far])
    assert (~far).sum() > 20  # ~52 expected: 2.6e6 mm³ of a 1e9 mm³ cube
    with pytest.raises(InputError):
        degrade_scan(points, 0, noise=-1.0)
    with pytest.raises(InputError):
        degrade_scan(points[:, :2], 0)


def _forearm_inside(body, side="L"):
    """Share of a forearm's and hand's vertices that, moved 3 mm out of the
    arm along their normals, are still inside the body's mesh (ray test)."""
    import trimesh

    from geomark.synth.yardstick import _below

    fore = _below(f"lowerarm01.{side}")
    mesh = trimesh.Trimesh(body.vertices, body.faces, process=False)
    return mesh.contains(body.vertices[fore] + 3.0 * mesh.vertex_normals[fore]).mean()


def test_a_hand_sunk_into_the_body_is_raised_until_it_rests_on_it(ansur):
    from geomark.synth.generate import PRESS_DEPTH, _clear_of_body
    from geomark.synth.yardstick import forearm_depth

    heavy = synth.make_subject(11, site="north_america", male=True, ansur=ansur, heavy=1.0)
    shape = heavy.phenotype, heavy.local_changes
    sunk = dataclasses.replace(heavy.pose, arm_abduction=(-2.0, -2.0))
    body = synth.make_body(*shape, sunk)
    # anny's skin does not collide: hung at -2° the hands pass into the body
    assert min(forearm_depth(body)) > 30.0
    assert _forearm_inside(body) > 0.5
    pose, cleared = _clear_of_body(*shape, sunk, body)
    assert max(forearm_depth(cleared)) <= PRESS_DEPTH
    assert _forearm_inside(cleared) < 0.02
    # ... at the least abduction that clears it: 0.2° lower it is too deep
    assert all(a > -2.0 for a in pose.arm_abduction)
    lower = tuple(a - 0.2 for a in pose.arm_abduction)
    deeper = forearm_depth(synth.make_body(*shape, dataclasses.replace(pose, arm_abduction=lower)))
    assert min(deeper) > PRESS_DEPTH
    # an arm clear of the body is left where it is
    free = synth.make_body(*shape, heavy.pose)
    assert max(forearm_depth(free)) == 0.0
    assert _clear_of_body(*shape, heavy.pose, free)[0] == heavy.pose
