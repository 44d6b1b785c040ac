"""The 3-D method (geomark.solid, method="geomark"): sections, parts, joints."""

import dataclasses

import numpy as np
import pytest
from generic import SAMPLES
from scipy.spatial import cKDTree

from geomark.errors import NotAHumanScanError
from geomark.estimate import DEFAULT_METHOD, METHODS, Geomark, estimate_markers
from geomark.evaluate import marker_errors
from geomark.io import Scan, read_landmarks, read_scan
from geomark.markers import FLAG_CUES_DISAGREE, FLAG_INFERRED, MARKER_NAMES
from geomark.pipeline import SolidStages
from geomark.preprocess import connected_pieces as blobs
from geomark.preprocess import prepare_scan
from geomark.solid import centre_line, find_parts, joint_markers
from geomark.solid.parts import OUTLINE_TOLERANCE, seen_all_round
from geomark.solid.sections import circle_centre, crease, cut_slabs
from geomark.synth.procedural import make_body
from geomark.truth import truth_markers


def ring(centre, radius, n=120, *, start=0.0, stop=2 * np.pi):
    angle = np.linspace(start, stop, n, endpoint=False)
    return np.column_stack([centre[0] + radius * np.cos(angle), centre[1] + radius * np.sin(angle)])


@pytest.fixture(scope="module")
def sample():
    scan = read_scan(SAMPLES / "subject_000.ply")
    truth = truth_markers(read_landmarks(SAMPLES / "subject_000.lnd"))
    return scan, truth


@pytest.fixture(scope="module")
def sample_parts(sample):
    prepared = prepare_scan(sample[0], rng=0)
    return prepared, find_parts(prepared.points, prepared.stature)


@pytest.fixture(scope="module")
def sample_errors():
    """geomark's marker minus the landmark truth on the six shipped samples, (6, 13, 3)."""
    out = []
    for i in range(6):
        scan = read_scan(SAMPLES / f"subject_{i:03d}.ply")
        truth = truth_markers(read_landmarks(SAMPLES / f"subject_{i:03d}.lnd"))
        out.append(estimate_markers(scan, rng=0).to_array() - truth.to_array())
    return np.array(out)


def test_head_and_elbows_are_not_set_back_on_the_samples(sample_errors):
    # the head sphere's centre lies behind the marker between the ears, and
    # the epicondyles less far behind the arm's axis than first fitted: the
    # samples (coached pose, another population than tune's) were 3.3-4.9 mm
    # (head) and 6.3 mm on average (elbows) too far back before either was fixed
    back = sample_errors[..., 1]
    assert np.all(np.abs(back[:, MARKER_NAMES.index("head")]) < 1.5)
    elbows = [MARKER_NAMES.index(f"{side}_elbow") for side in ("left", "right")]
    assert abs(back[:, elbows].mean()) < 5.0


# --- sections -------------------------------------------------------------


def test_circle_centre_of_a_whole_ring_and_of_its_front_half():
    whole = ring((30.0, -12.0), 45.0)
    front = ring((30.0, -12.0), 45.0, start=np.pi, stop=2 * np.pi)  # y below the centre only
    for xy in (whole, front):
        centre, radius = circle_centre(xy)
        np.testing.assert_allclose(centre, [30.0, -12.0], atol=1e-6)
        assert radius == pytest.approx(45.0)
    # the mean of the front half lies 2r/pi in front of the centre: what a fit avoids
    assert front.mean(axis=0)[1] == pytest.approx(-12.0 - 2 * 45.0 / np.pi, abs=0.5)


def test_the_geometric_fit_matches_scipy_and_is_not_pulled_forward_by_noise():
    from scipy.optimize import least_squares

    from geomark.solid.sections import sphere_fit

    rng = np.random.default_rng(4)
    shifts = {"algebraic": [], "geometric": []}
    for _ in range(40):
        # the front 140 degrees of a 50 mm leg seen by one camera, 5 mm range noise
        angle = rng.uniform(np.radians(200), np.radians(340), 150)
        xy = np.column_stack([50 * np.cos(angle), 50 * np.sin(angle)])
        xy[:, 1] += rng.normal(0.0, 5.0, len(xy))
        centre, radius = sphere_fit(xy)
        reference = least_squares(
            lambda p, xy=xy: np.linalg.norm(xy - p[:2], axis=1) - p[2], [0.0, 0.0, 50.0]
        ).x
        np.testing.assert_allclose([*centre, radius], reference, atol=0.05)
        shifts["geometric"].append(centre[1])
        shifts["algebraic"].append(sphere_fit(xy, iterations=0)[0][1])
    # the algebraic (Kasa) fit alone is pulled towards the arc (-y); the geometric one far less
    assert np.mean(shifts["algebraic"]) < -4.0
    assert abs(np.mean(shifts["geometric"])) < 0.5 * abs(np.mean(shifts["algebraic"]))


def test_circle_centre_falls_back_to_the_mean_of_too_few_or_collinear_points():
    few = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    np.testing.assert_allclose(circle_centre(few)[0], few.mean(axis=0))
    line = np.column_stack([np.linspace(0, 100, 20), np.zeros(20)])
    np.testing.assert_allclose(circle_centre(line)[0], [50.0, 0.0])


def test_blobs_split_what_does_not_touch():
    left, right = ring((-150.0, 0.0), 50.0), ring((150.0, 0.0), 50.0)
    labels = blobs(np.concatenate([left, right]), cell=10.0)
    assert len(set(labels[:120])) == 1 and len(set(labels[120:])) == 1
    assert labels[0] != labels[-1]
    touching = blobs(np.concatenate([ring((-48.0, 0.0), 50.0), ring((48.0, 0.0), 50.0)]), 10.0)
    assert len(set(touching)) == 1


def test_crease_finds_an_arm_pressed_against_the_trunk():
    # a trunk (ellipse 150 x 100 mm half axes) and an arm (r = 45) against its left side
    angle = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    trunk = np.column_stack([150 * np.cos(angle), 100 * np.sin(angle)])
    arm = ring((190.0, 0.0), 45.0, n=150)
    arm = arm[arm[:, 0] > 150.0]  # the part of the arm outside the trunk
    trunk = trunk[~((trunk[:, 0] > 140.0) & (np.abs(trunk[:, 1]) < 30.0))]  # hidden in the contact
    both = np.concatenate([trunk, arm])
    cut = crease(both, 0.0, +1)
    assert cut is not None and 135.0 <= cut <= 170.0
    assert crease(trunk, 0.0, +1) is None  # a bare convex trunk has none
    assert crease(both, 0.0, -1) is None  # nor its right side
    # a single view sees only the front (y < 0): the front alone shows the crease
    assert crease(both[both[:, 1] < 0], 0.0, +1, all_round=False) is not None


def test_crease_of_a_sparse_single_view_finds_an_upper_arm_at_the_chests_side():
    from geomark.solid.parts import _crease_scale

    # a flash view's slab: 7 mm between the trunk's points (150 x 100 mm
    # half axes), an upper arm (r = 40) at its left side 30 mm in front of
    # its widest point, the front half seen; its crease is about 15 mm deep
    trunk = ring((0.0, 0.0), 1.0, n=90) * [150.0, 100.0]
    arm = ring((185.0, -30.0), 40.0, n=20)
    trunk = trunk[np.hypot(trunk[:, 0] - 185.0, trunk[:, 1] + 30.0) >= 40.0]
    arm = arm[(arm[:, 0] / 150.0) ** 2 + (arm[:, 1] / 100.0) ** 2 > 1.0]
    front = np.concatenate([trunk, arm])
    front = front[front[:, 1] < 0]
    scale = _crease_scale(30.0)  # a flash scan's grid cell
    cut = crease(front, 0.0, +1, all_round=False, **scale)
    assert cut is not None and 120.0 <= cut <= 170.0
    # a set-back of 0.8 cells (24 mm), asked before, missed it
    assert crease(front, 0.0, +1, all_round=False, bin_width=scale["bin_width"], depth=24.0) is None


def test_crease_ignores_the_dip_between_the_breasts():
    angle = np.linspace(0, 2 * np.pi, 600, endpoint=False)
    trunk = np.column_stack([150 * np.cos(angle), 100 * np.sin(angle)])
    breasts = np.concatenate([ring((-60.0, -95.0), 40.0), ring((60.0, -95.0), 40.0)])
    breasts = breasts[breasts[:, 1] < -95.0]
    assert crease(np.concatenate([trunk, breasts]), 0.0, +1) is None


def test_legs_are_not_followed_into_a_forearm_lying_across_a_thigh():
    from geomark.solid.parts import _follow_legs

    rng = np.random.default_rng(0)

    def tube(x, r, z0, z1, n):
        a = rng.uniform(0, 2 * np.pi, n)
        return np.column_stack([x + r * np.cos(a), r * np.sin(a), rng.uniform(z0, z1, n)])

    # two legs (r = 70 mm) up to a trunk at 800 mm, and 700-725 mm up a
    # forearm lying across the front of the left thigh, 330 mm long
    forearm = np.column_stack(
        [rng.uniform(60, 180, 6000), rng.uniform(-400, -70, 6000), rng.uniform(700, 725, 6000)]
    )
    points = np.concatenate(
        [tube(120, 70, 0, 800, 40000), tube(-120, 70, 0, 800, 40000),
         tube(0, 200, 800, 1000, 20000), forearm]
    )  # fmt: skip
    sections, crotch, _ = _follow_legs(cut_slabs(points, 10.0), 1700.0, 10.0, 0.0)
    assert crotch > 790.0  # not where the forearm's section met the other leg's
    left = sections[1]
    assert np.all(np.hypot(left[:, 1] - 120.0, left[:, 2]) < 20.0), left.round(0)


def _thighs_and_a_hand(rng, *, hand, noise=0.0):
    """Two legs (cones, radius 60 mm at the floor to 75 mm at the crotch,
    800 mm up) under a trunk, seen all round; with ``hand``, a hand (an
    elliptic tube 24 x 70 mm, 530-690 mm up) lying on the left thigh's
    front-outer side, 45° from its outer side. Returns the points and a
    mask of the hand's."""
    z = rng.uniform(0, 800, 80000)
    a = rng.uniform(0, 2 * np.pi, len(z))
    r = 60.0 + 15.0 * z / 800.0
    legs = [np.column_stack([x + r * np.cos(a), r * np.sin(a), z]) for x in (120.0, -120.0)]
    a = rng.uniform(0, 2 * np.pi, 20000)
    trunk = np.column_stack([200 * np.cos(a), 120 * np.sin(a), rng.uniform(800, 1000, len(a))])
    parts = [*legs, trunk]
    if hand:
        u = np.array([np.cos(np.pi / 4), -np.sin(np.pi / 4)])  # outwards and forwards
        v = np.array([u[1], -u[0]])
        b = rng.uniform(0, 2 * np.pi, 8000)
        hz = rng.uniform(530, 690, len(b))
        centre = np.array([120.0, 0.0]) + (60.0 + 15.0 * hz / 800.0 + 8.0)[:, None] * u
        xy = centre + 12.0 * np.cos(b)[:, None] * u + 35.0 * np.sin(b)[:, None] * v
        parts.append(np.column_stack([xy, hz]))
        # a surface scan sees neither the thigh under the hand nor the hand inside the thigh
        thigh = legs[0]
        rel = thigh[:, :2] - np.array([120.0, 0.0])
        along = rel @ u - (60.0 + 15.0 * thigh[:, 2] / 800.0 + 8.0)
        under = (
            (np.abs(along) < 12)
            & (np.abs(rel @ v) < 35)
            & (thigh[:, 2] > 530)
            & (thigh[:, 2] < 690)
        )
        parts[0] = thigh[~under]
        hand_points = parts[-1]
        inside = (
            np.hypot(hand_points[:, 0] - 120.0, hand_points[:, 1])
            < 60.0 + 15.0 * hand_points[:, 2] / 800.0
        )
        parts[-1] = hand_points[~inside]
    points = np.concatenate(parts)
    is_hand = np.zeros(len(points), dtype=bool)
    if hand:
        is_hand[-len(parts[-1]) :] = True
    return points + rng.normal(0, noise, points.shape), is_hand


def test_a_hand_on_the_front_of_the_thigh_is_taken_off_the_leg():
    from geomark.solid.parts import _follow_legs

    rng = np.random.default_rng(3)
    points, is_hand = _thighs_and_a_hand(rng, hand=True)
    sections, crotch, loose = _follow_legs(cut_slabs(points, 10.0), 1700.0, 10.0, 0.0)
    hand = points[is_hand]
    taken = cKDTree(loose[1]).query(hand)[0] < 1e-9 if len(loose[1]) else np.zeros(len(hand), bool)
    # the hand's part standing out of the thigh by more than the tolerance
    # is taken with the arm (its sides, closer to the skin, stay) ...
    proud = np.hypot(hand[:, 0] - 120.0, hand[:, 1]) - (60.0 + 15.0 * hand[:, 2] / 800.0)
    assert taken[proud > OUTLINE_TOLERANCE + 2.0].mean() > 0.95
    # ... and none of the thigh: what was taken is the hand's
    assert cKDTree(hand).query(loose[1])[0].max() < 1e-9
    assert len(loose[-1]) == 0
    # the leg's sections stay on the thigh's axis beside the hand
    left = sections[1][(sections[1][:, 0] > 530) & (sections[1][:, 0] < 690)]
    assert len(left) > 10 and np.all(np.hypot(left[:, 1] - 120.0, left[:, 2]) < 3.0), left.round(0)


@pytest.mark.parametrize("noise", [0.0, 3.0])
def test_a_bare_thigh_gives_nothing_to_the_arms(noise):
    from geomark.solid.parts import _follow_legs

    points, _ = _thighs_and_a_hand(np.random.default_rng(4), hand=False, noise=noise)
    _, _, loose = _follow_legs(cut_slabs(points, 10.0), 1700.0, 10.0, 0.0)
    assert len(loose[1]) == 0 and len(loose[-1]) == 0


def test_slabs_hold_every_point_once():
    rng = np.random.default_rng(0)
    points = rng.uniform([-100, -100, 0], [100, 100, 1000], (5000, 3))
    slabs = cut_slabs(points, 25.0)
    taken = np.concatenate([slabs.take(i) for i in range(slabs.count)])
    assert len(taken) == len(points)
    assert np.all(np.floor(slabs.take(7)[:, 2] / 25.0) == 7)
    assert len(slabs.between(100.0, 200.0)) == np.sum((points[:, 2] >= 100) & (points[:, 2] < 200))


def test_centre_line_follows_a_bent_tube_round_its_bend():
    rng = np.random.default_rng(1)
    # an L: 300 mm down the z axis, then 250 mm along +x; 40 mm radius
    t = rng.uniform(0, 1, 6000)
    angle = rng.uniform(0, 2 * np.pi, 6000)
    down = t < 300 / 550
    s = t * 550
    axis = np.where(down[:, None], np.column_stack([0 * s, 0 * s, 300 - s]),
                    np.column_stack([s - 300, 0 * s, 0 * s]))  # fmt: skip
    ring_down = np.column_stack([40 * np.cos(angle), 40 * np.sin(angle), 0 * angle])
    ring_along = np.column_stack([0 * angle, 40 * np.cos(angle), 40 * np.sin(angle)])
    cloud = axis + np.where(down[:, None], ring_down, ring_along)
    line, along = centre_line(cloud)
    assert line[0, 2] > 250 and along[-1] > 450
    # away from its ends (the path from a rim point across the tube's open
    # end, about one radius), the line keeps to the L's axis
    corner = np.zeros(3)
    to_axis = np.minimum(
        _to_segment(line, np.array([0.0, 0.0, 300.0]), corner),
        _to_segment(line, corner, np.array([250.0, 0.0, 0.0])),
    )
    assert np.all(to_axis[5:-5] < 20.0), to_axis.round(0)
    assert line[-1, 0] > 200  # it reaches the end of the L's second arm


def test_centre_line_with_a_reach_keeps_to_the_limb_beside_something_attached():
    rng = np.random.default_rng(2)
    # a tube 600 mm down the z axis (40 mm radius), and a sheet 180-260 mm
    # beside it hanging from a bridge at 300 mm: the sheet lies as far along
    # the path from the top as the tube's lower half
    a = rng.uniform(0, 2 * np.pi, 6000)
    tube = np.column_stack([40 * np.cos(a), 40 * np.sin(a), rng.uniform(0, 600, 6000)])
    bridge = np.column_stack(
        [rng.uniform(40, 180, 300), rng.uniform(-5, 5, 300), rng.uniform(295, 305, 300)]
    )
    sheet = np.column_stack(
        [rng.uniform(180, 260, 3000), rng.uniform(-5, 5, 3000), rng.uniform(100, 300, 3000)]
    )
    cloud = np.concatenate([tube, bridge, sheet])
    plain, plain_along = centre_line(cloud)
    line, along = centre_line(cloud, reach=128.0)
    below = (along > 440) & (along < 620)  # the tube below the bridge, short of its end
    assert below.sum() >= 8
    assert np.abs(line[below, 0]).max() < 20.0, line[below].round(0)
    assert line[:, 2].min() < 30.0  # followed to the tube's end
    # without a reach the line's steps are the means of the tube and the sheet
    assert np.abs(plain[(plain_along > 440) & (plain_along < 620), 0]).max() > 100.0


def _to_segment(points, a, b):
    t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1)


# --- parts ----------------------------------------------------------------


def test_parts_of_a_sample_scan(sample_parts):
    prepared, parts = sample_parts
    h = prepared.stature
    assert parts.all_round
    assert 0.42 * h < parts.crotch < 0.53 * h
    assert 0.80 * h < parts.neck < 0.93 * h
    for side in (1, -1):
        leg = parts.legs[side]
        assert np.all(side * (leg[:, 1] - parts.midline) > 0)  # each leg on its own side
        arm = parts.arms[side]
        assert len(arm) > 1000 and np.all(side * (arm[:, 0] - parts.midline) > 0)
    assert parts.head[:, 2].min() >= parts.neck and parts.torso[:, 2].max() < parts.neck


def test_a_single_view_is_told_from_an_all_round_scan(sample_parts):
    prepared, parts = sample_parts
    points = prepared.points
    band = points[
        (points[:, 2] > 0.55 * prepared.stature) & (points[:, 2] < 0.75 * prepared.stature)
    ]
    assert seen_all_round(band, parts.midline, prepared.stature)
    front = band[band[:, 1] < np.median(band[:, 1])]
    assert not seen_all_round(front, parts.midline, prepared.stature)


def _tube(centre, axes, z0, z1, spacing=4.0):
    """Points on an upright elliptic tube, about ``spacing`` mm apart."""
    n = int(2 * np.pi * max(axes) / spacing)
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rows = [
        np.column_stack([centre[0] + axes[0] * np.cos(angle), centre[1] + axes[1] * np.sin(angle),
                         np.full(n, z)])
        for z in np.arange(z0, z1, spacing)
    ]  # fmt: skip
    return np.concatenate(rows)


def test_thick_thighs_are_followed_up_to_where_they_meet():
    # thighs of 125 mm radius (wider than the step the legs may jump per
    # slab) meeting in a wide pelvis at 800 mm: the crotch is found there,
    # not at the top of the search
    h = 1700.0
    legs = [_tube((side * 140.0, 0.0), (125.0, 125.0), 0.0, 800.0) for side in (1, -1)]
    pelvis = _tube((0.0, 0.0), (270.0, 150.0), 800.0, 1150.0)
    parts = find_parts(np.concatenate(legs + [pelvis]), h)
    assert 790.0 < parts.crotch < 830.0
    for side in (1, -1):
        np.testing.assert_allclose(parts.legs[side][:, 1], side * 140.0, atol=5.0)


def test_a_forearm_held_in_front_of_the_pelvis_is_an_arm_not_the_trunk():
    # a bent forearm 25 mm in front of the belly, inside the hips' width:
    # a piece of its own, wholly in front of the trunk
    h = 1700.0
    legs = [_tube((side * 110.0, 0.0), (70.0, 70.0), 0.0, 800.0) for side in (1, -1)]
    trunk = _tube((0.0, 0.0), (180.0, 110.0), 800.0, 1400.0)
    forearm = _tube((100.0, -170.0), (35.0, 35.0), 830.0, 1000.0)
    parts = find_parts(np.concatenate(legs + [trunk, forearm]), h)
    in_front = parts.torso[(parts.torso[:, 2] > 850.0) & (parts.torso[:, 2] < 980.0)]
    assert in_front[:, 1].min() > -120.0
    arm = parts.arms[1]
    assert ((arm[:, 1] < -130.0) & (arm[:, 2] > 850.0) & (arm[:, 2] < 980.0)).sum() > 100


def test_a_hip_below_the_trunk_is_placed_from_the_thighs(sample_parts):
    prepared, parts = sample_parts
    h = prepared.stature
    # no trunk points within 0.1 of stature above the crotch: the hip joint
    # heights fall where only the two thighs are
    high = dataclasses.replace(parts, torso=parts.torso[parts.torso[:, 2] > parts.crotch + 0.1 * h])
    markers, flags = joint_markers(high, prepared.points)
    for side, name in ((1, "left"), (-1, "right")):
        hip = markers[MARKER_NAMES.index(f"{name}_hip")]
        assert "not_found" not in flags[f"{name}_hip"]
        leg = parts.legs[side][-1]
        # between the midline and the thigh's outer side, inside its depth
        assert 0 < side * (hip[0] - parts.midline) < side * (leg[1] - parts.midline) + leg[3]
        assert leg[2] - leg[3] < hip[1] < leg[2] + leg[3]


def test_a_hand_against_the_pelvis_side_does_not_move_the_hip_forwards(sample_parts):
    prepared, parts = sample_parts
    h = prepared.stature
    before, _ = joint_markers(parts, prepared.points)
    hip = before[MARKER_NAMES.index("left_hip")]
    # a forearm hanging forwards against the side of the hip: 600 points 150
    # mm in front of the joint, at the pelvis' outer side
    rng = np.random.default_rng(0)
    side_x = np.quantile(parts.torso[:, 0], 0.98)
    hand = np.column_stack(
        [
            rng.uniform(side_x - 30.0, side_x, 600),
            rng.uniform(hip[1] - 200.0, hip[1] - 150.0, 600),
            rng.uniform(hip[2] - 0.015 * h, hip[2] + 0.015 * h, 600),
        ]
    )
    touched = dataclasses.replace(parts, torso=np.concatenate([parts.torso, hand]))
    after, _ = joint_markers(touched, prepared.points)
    for name in ("left_hip", "right_hip"):
        i = MARKER_NAMES.index(name)
        assert abs(after[i, 1] - before[i, 1]) < 2.0


def _trunk_with_back(h, back, spacing=5.0):
    """An elliptic trunk from 0.38 to 0.78 of stature whose back lies
    ``back(z)`` mm behind the midline (its front 100 mm in front)."""
    z = np.arange(0.38 * h, 0.78 * h, spacing / 2)
    angle = np.linspace(0.0, 2 * np.pi, 160, endpoint=False)
    zz, aa = np.meshgrid(z, angle)
    depth = np.where(np.sin(aa) > 0, back(zz), 100.0)
    return np.column_stack([150.0 * np.cos(aa).ravel(), (depth * np.sin(aa)).ravel(), zz.ravel()])


def test_the_buttock_is_the_back_profiles_highest_point_below_the_small_of_the_back():
    from geomark.solid.joints import BUTTOCK_RULE, HIP_HEIGHT, buttock_height, hip_height
    from geomark.solid.parts import Parts

    h = 1700.0

    def parts_of(points, all_round=True):
        return Parts(h, 0.0, 0.45 * h, 0.85 * h, all_round, {}, {}, np.empty((0, 3)), points)

    for top in (0.50 * h, 0.54 * h):
        # buttock bulge at ``top``, the small of the back at 0.63 H, the
        # shoulder blades above (higher than the buttock)
        def back(z, top=top):
            bulge = 30 * np.exp(-(((z - top) / 40) ** 2))
            return 120 + bulge + 60 * np.clip((z - 0.63 * h) / 200, 0, None)

        points = _trunk_with_back(h, back)
        parts = parts_of(points)
        assert buttock_height(parts, points) == pytest.approx(top, abs=6.0)
        expected = BUTTOCK_RULE[0] * h + BUTTOCK_RULE[1] * top + BUTTOCK_RULE[2]
        assert hip_height(parts, points, 500.0) == pytest.approx(expected, abs=0.02 * h)
        # a single view has no back to read: stature and the knees
        one_view = parts_of(points, all_round=False)
        assert hip_height(one_view, points, 500.0) == HIP_HEIGHT[0] * h + HIP_HEIGHT[1] * 500.0
    # a back that only slopes away upwards has no buttock
    flat = _trunk_with_back(h, lambda z: 200.0 - 0.1 * z)
    assert buttock_height(parts_of(flat), flat) is None


def _legs_into_a_pelvis(h, crotch, *, meet=None, spacing=4.0, rng=None):
    """Two thighs (80 mm radius) 30 mm apart up to ``crotch``, a pelvis above
    it; with ``meet`` the thighs touch from that height up (no gap)."""
    legs = []
    for side in (1, -1):
        if meet is None:
            legs.append(_tube((side * 95.0, 0.0), (80.0, 80.0), 0.30 * h, crotch, spacing))
        else:
            legs.append(_tube((side * 95.0, 0.0), (80.0, 80.0), 0.30 * h, meet, spacing))
            legs.append(_tube((side * 80.0, 0.0), (80.0, 80.0), meet, crotch, spacing))
    points = np.concatenate(legs + [_tube((0.0, 0.0), (180.0, 110.0), crotch, 0.62 * h, spacing)])
    if rng is not None:
        points += rng.normal(0.0, 1.0, points.shape)  # a scanner's noise across the view
    return points


@pytest.mark.parametrize("spacing", [4.0, 9.0])
def test_the_crotch_is_where_the_gap_between_the_thighs_closes(spacing):
    from geomark.solid.joints import (
        CROTCH_TO_HIP,
        CROTCH_WEIGHT,
        HIP_HEIGHT,
        crotch_height,
        hip_height,
    )
    from geomark.solid.parts import Parts

    h = 1700.0

    def parts_of(points):
        return Parts(h, 0.0, 0.45 * h, 0.85 * h, False, {}, {}, np.empty((0, 3)), points)

    rng = np.random.default_rng(3)
    rule = HIP_HEIGHT[0] * h + HIP_HEIGHT[1] * 500.0
    hips = []
    for crotch in (0.47 * h, 0.47 * h + 40.0):
        points = _legs_into_a_pelvis(h, crotch, spacing=spacing, rng=rng)
        found = crotch_height(parts_of(points), points)
        assert found == pytest.approx(crotch, abs=0.006 * h)
        hips.append(hip_height(parts_of(points), points, 500.0))
        expected = CROTCH_WEIGHT * (found + CROTCH_TO_HIP * h) + (1 - CROTCH_WEIGHT) * rule
        assert hips[-1] == pytest.approx(expected)
    # the hip follows the crotch by the crotch's weight
    assert hips[1] - hips[0] == pytest.approx(CROTCH_WEIGHT * 40.0, abs=0.006 * h)
    # thighs meeting from 0.40 of stature up: no crotch read, the rule alone
    points = _legs_into_a_pelvis(h, 0.47 * h, meet=0.40 * h, spacing=spacing, rng=rng)
    assert crotch_height(parts_of(points), points) is None
    assert hip_height(parts_of(points), points, 500.0) == rule


def test_group_quantile_matches_numpy():
    from geomark.solid.sections import group_quantile

    rng = np.random.default_rng(3)
    groups = rng.integers(0, 9, 400)
    values = rng.normal(size=400)
    got = group_quantile(groups, values, 11, 0.98, least=40)
    for g in range(11):
        mine = values[groups == g]
        if len(mine) >= 40:
            assert got[g] == pytest.approx(np.quantile(mine, 0.98), abs=1e-12)
        else:
            assert np.isnan(got[g])


def test_no_legs_is_not_a_person():
    rng = np.random.default_rng(0)
    angle = rng.uniform(0, 2 * np.pi, 20_000)
    pole = np.column_stack([100 * np.cos(angle), 100 * np.sin(angle), rng.uniform(0, 1700, 20_000)])
    with pytest.raises(NotAHumanScanError, match="two legs"):
        find_parts(pole, 1700.0)


def test_legs_a_sparse_grid_joins_are_still_two_legs(monkeypatch):
    from geomark.solid import parts as solid_parts

    # a sparse scan of legs standing close: the grid the slabs are cut into
    # pieces on joins them in nearly every slab, the gap between them stays
    body = make_body(4000, person=5, leg_spread=0.04, rng=1)
    prepared = prepare_scan(body.points, rng=0)
    found = find_parts(prepared.points, prepared.stature)
    for side in (1, -1):
        assert len(found.legs[side]) >= 5
        assert np.all(side * (found.legs[side][:, 1] - found.midline) > 0)
    markers, _ = joint_markers(found, prepared.points)
    errors = np.linalg.norm(prepared.frame.to_input(markers) - body.truth.to_array(), axis=1)
    ankles = [MARKER_NAMES.index(n) for n in ("left_ankle", "right_ankle")]
    assert np.all(errors[ankles] < 30.0)
    # counting only the slabs where they are separate pieces refused them
    monkeypatch.setattr(solid_parts, "LEGS_GAP", np.inf)
    with pytest.raises(NotAHumanScanError, match="apart in only"):
        find_parts(prepared.points, prepared.stature)


# --- joints -----------------------------------------------------------------


def test_the_ears_follow_a_head_tilted_sideways():
    from geomark.solid.joints import head_centre
    from geomark.solid.parts import Parts

    h = 1700.0
    rng = np.random.default_rng(5)
    # a neck (55 mm radius) from 1450 mm up into a head sphere (90 mm) centred at 1610 mm
    neck = _tube((0.0, 0.0), (55.0, 55.0), 1450.0, 1540.0)
    sphere = rng.normal(size=(4000, 3))
    sphere = 90.0 * sphere / np.linalg.norm(sphere, axis=1, keepdims=True) + [0.0, 0.0, 1610.0]
    upright = np.concatenate([neck, sphere[sphere[:, 2] > 1540.0]])
    pivot = np.array([0.0, 0.0, 1450.0])

    def ears(points):
        return head_centre(Parts(h, 0.0, 0.45 * h, 1450.0, True, {}, {}, points, np.empty((0, 3))))

    straight = ears(upright)
    for tilt in np.radians([20.0, -25.0]):
        # head and neck tilted sideways about the neck's base: the marker
        # between the ears turns with them (a fixed downward offset from the
        # sphere's centre would be 4.7 mm off at 20 degrees)
        c, s = np.cos(tilt), np.sin(tilt)
        turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        tilted = ears((upright - pivot) @ turn.T + pivot)
        # (within 2.5 mm: the neck's horizontal section of a tilted neck lies a
        # little off its axis)
        np.testing.assert_allclose(tilted, (straight - pivot) @ turn.T + pivot, atol=2.5)


def test_the_knee_is_placed_between_its_height_and_the_legs_bend():
    from geomark.solid.joints import (
        KNEE_BEND_BELOW,
        KNEE_BEND_WEIGHT,
        KNEE_HEIGHT,
        SINGLE_VIEW_KNEE,
        knee_height,
    )

    h = 1700.0
    z = np.arange(100.0, 800.0, 10.0)
    for bend in (0.27 * h, 0.30 * h):
        # the sections' centre moves 30 mm forwards round the bend
        forwards = -15 * np.tanh((z - bend) / 30)
        leg = np.column_stack([z, np.zeros_like(z), forwards, np.full_like(z, 50)])
        w = KNEE_BEND_WEIGHT
        expected = (1 - w) * KNEE_HEIGHT * h + w * (bend + KNEE_BEND_BELOW * h)
        assert knee_height(leg, h) == pytest.approx(expected, abs=3.0)
        # a single view's bend, read on the sections' front halves, lies lower
        w, lower = SINGLE_VIEW_KNEE
        expected = (1 - w) * KNEE_HEIGHT * h + w * (bend + (KNEE_BEND_BELOW + lower) * h)
        assert knee_height(leg, h, all_round=False) == pytest.approx(expected, abs=3.0)
    short = np.column_stack([z[z < 450], np.zeros(35), np.zeros(35), np.full(35, 50)])
    assert knee_height(short, h) == KNEE_HEIGHT * h


def test_section_radii_of_a_tube():
    from geomark.solid.joints import section_radii

    rng = np.random.default_rng(0)
    angle, z = rng.uniform(0, 2 * np.pi, 4000), rng.uniform(0, 300, 4000)
    tube = np.column_stack([30 * np.cos(angle), 30 * np.sin(angle), z])
    line = np.column_stack([np.zeros(21), np.zeros(21), np.arange(0, 301, 15.0)])
    np.testing.assert_allclose(section_radii(tube, line)[1:-1], 30.0, atol=1.0)


def test_the_wrist_is_the_narrowest_section_before_the_hand():
    from geomark.solid.joints import wrist_section

    h = 1700.0
    along = np.arange(0.0, 600.0, 15.0)
    # forearm tapering from 40 to 25 mm at 450 mm, then the hand widening to 45
    radii = np.interp(along, [0, 450, 540, 599], [40, 25, 45, 30])
    assert along[wrist_section(along, radii, h)] == pytest.approx(450.0, abs=15.0)
    assert wrist_section(along, np.linspace(40, 25, len(along)), h) is None  # no hand
    assert wrist_section(along[:4], radii[:4], h) is None


def _path_lengths(line):
    """A polyline's path length at each of its points, from its first."""
    return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))]


def _tube_along(start, stop, radius, n, rng, *, arc=2 * np.pi):
    """Points on a tube round the segment start-stop (an arc of it facing -y)."""
    start, stop = np.asarray(start, float), np.asarray(stop, float)
    u = (stop - start) / np.linalg.norm(stop - start)
    e1 = np.cross(u, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    e2 *= -np.sign(e2[1]) if e2[1] else 1.0  # e2 towards the front (-y)
    t, angle = rng.uniform(0, 1, n), rng.uniform(-arc / 2, arc / 2, n)
    ring = radius * (np.cos(angle)[:, None] * e2 + np.sin(angle)[:, None] * e1)
    return start + t[:, None] * (stop - start) + ring


def test_the_upper_arms_angle_from_its_centre_line_and_a_raised_arms_shoulder():
    from geomark.solid.joints import upper_arm_angle

    h, rng = 1700.0, np.random.default_rng(5)
    for side in (1, -1):
        for degrees in (5.0, 45.0):
            a = np.radians(degrees)
            top = np.array([side * 200.0, 0.0, 1400.0])
            elbow = top + 300.0 * np.array([side * np.sin(a), 0.0, -np.cos(a)])
            forearm = elbow + np.array([0.0, -250.0, -120.0])  # bent forwards
            cloud = np.concatenate(
                [
                    _tube_along(top, elbow, 40.0, 3000, rng),
                    _tube_along(elbow, forearm, 35.0, 2500, rng),
                ]
            )
            line, along = centre_line(cloud, start=top)
            assert upper_arm_angle(cloud, line, along, side, h) == pytest.approx(
                np.sin(a), abs=0.06
            )


def test_a_raised_arm_brings_the_shoulder_nearer_the_midline(sample_parts):
    from geomark.solid.joints import shoulder_centre

    prepared, parts = sample_parts
    for side in (1, -1):
        hanging = shoulder_centre(parts, side, prepared.points, np.sin(np.radians(10.0)))
        raised = shoulder_centre(parts, side, prepared.points, np.sin(np.radians(50.0)))
        assert 0 < side * (hanging[0] - raised[0]) < 0.03 * prepared.stature


def test_the_shoulder_marker_moves_with_the_arms_angle_and_the_chain_keeps_its_anchor(
    sample_parts, monkeypatch
):
    from geomark.solid import joints

    prepared, parts = sample_parts
    h, at_anchor = prepared.stature, np.sin(np.radians(joints.SHOULDER_ARM_ANGLE))
    for side, degrees in ((1, 20.0), (1, -12.0), (-1, 20.0)):
        # the arm (the sample's at 22 degrees) swung out (raised) or in about its top
        arm = parts.arms[side]
        top = arm[np.argmax(arm[:, 2])]
        a = np.radians(-side * degrees)
        c, s = np.cos(a), np.sin(a)
        turn = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        swung = dataclasses.replace(parts, arms=parts.arms | {side: (arm - top) @ turn.T + top})
        shoulder, elbow, wrist, _ = joints.arm_joints(swung, side, prepared.points)
        cloud, line, along = joints.arm_centre_line(swung.arms[side], h)
        sine = joints.upper_arm_angle(cloud, line, along, side, h)
        monkeypatch.setattr(joints, "SHOULDER_WITH_ARM", (0.0, 0.0))
        monkeypatch.setattr(joints, "MARKER_LATERAL", joints.MARKER_LATERAL[:2] + (0.0,))
        monkeypatch.setattr(joints, "MARKER_WITH_ELBOW", (joints.MARKER_WITH_ELBOW[0], 0.0))
        unmoved, same_elbow, same_wrist, _ = joints.arm_joints(swung, side, prepared.points)
        monkeypatch.undo()
        move = shoulder - unmoved
        # inwards, forwards and up for an arm raised beyond 22 degrees, the other way below
        beyond = sine - at_anchor
        assert np.sign(beyond) == np.sign(degrees) and abs(beyond) > 0.1
        assert side * move[0] * beyond < 0 and move[1] * beyond > 0 and move[2] * beyond > 0
        assert np.linalg.norm(move) < 0.01 * h
        np.testing.assert_allclose(same_elbow, elbow)  # found from the anchor, not the marker
        np.testing.assert_allclose(same_wrist, wrist)
        # the anchor itself is left where the chain found it (only moved sideways, below)
        anchor = joints.shoulder_centre(swung, side, prepared.points, sine)
        np.testing.assert_allclose(unmoved[1:], anchor[1:])


def test_the_shoulder_marker_comes_in_with_the_upper_arms_angle_to_the_elbow(sample_parts):
    # where the elbow was found, the upper arm's angle is read from the
    # anchor to the elbow (the centre line's own direction scatters for
    # raised arms), and the marker comes in by MARKER_WITH_ELBOW per unit sine
    from geomark.solid import joints

    prepared, parts = sample_parts
    h = prepared.stature
    angle, per_sine = joints.MARKER_WITH_ELBOW
    for side in (1, -1):
        shoulder, elbow, _, _ = joints.arm_joints(parts, side, prepared.points)
        anchor = joints.arm_line(parts, side, prepared.points).anchor
        sine = joints.upper_arm_angle(
            *joints.arm_centre_line(parts.arms[side], h)[:3], side, h
        )  # fmt: skip
        markers = {}
        for degrees in (10.0, 40.0):
            a = np.radians(degrees)
            at = anchor + 0.136 * h * np.array([side * np.sin(a), 0.0, -np.cos(a)])
            markers[degrees] = joints.shoulder_marker(
                parts, side, prepared.points, anchor, sine, elbow=at
            )  # fmt: skip
        inward = side * (markers[10.0][0] - markers[40.0][0])
        expected = per_sine * (np.sin(np.radians(40.0)) - np.sin(np.radians(10.0))) * h
        assert inward == pytest.approx(expected)
        np.testing.assert_allclose(markers[10.0][1:], markers[40.0][1:])
        # arm_joints places the marker by its own elbow
        found = joints.shoulder_marker(parts, side, prepared.points, anchor, sine, elbow=elbow)
        np.testing.assert_allclose(shoulder, found)


def test_shoulders_carried_sideways_over_the_trunks_midline_move_their_markers(sample_parts):
    from geomark.solid.joints import BAND_BELOW_TOP, SHOULDER_DROP, shoulder_marker

    prepared, parts = sample_parts
    h = prepared.stature
    anchor_z = 0.8 * h
    # everything from just under the band below the shoulder's top up moved
    # 30 mm to the left, the trunk's midline (read lower down) left where it
    # was: a lean
    band_bottom = anchor_z + (SHOULDER_DROP - BAND_BELOW_TOP[0]) * h
    leaning = prepared.points.copy()
    leaning[leaning[:, 2] > band_bottom - 20.0, 0] += 30.0
    for side in (1, -1):
        anchor = np.array([parts.midline + side * 180.0, 0.0, anchor_z])
        upright = shoulder_marker(parts, side, prepared.points, anchor, None)
        leant = shoulder_marker(parts, side, leaning, anchor, None)
        # the band's breadth and middle both move; the marker goes with them
        assert leant[0] - upright[0] == pytest.approx(30.0, abs=3.0)
        np.testing.assert_allclose(leant[1:], upright[1:])


def test_a_shrugged_shoulder_reads_its_breadth_below_its_own_top(sample_parts):
    from geomark.solid.joints import shoulder_marker

    prepared, parts = sample_parts
    h = prepared.stature
    for side in (1, -1):
        anchor = np.array([parts.midline + side * 180.0, 0.0, 0.8 * h])
        marker = shoulder_marker(parts, side, prepared.points, anchor, None)
        # the shoulder's top 40 mm higher (the anchor with it), the body below
        # as it was: the marker is read from a band 40 mm higher, over the
        # shoulder's narrower top, not from where it was
        raised = shoulder_marker(parts, side, prepared.points, anchor + [0.0, 0.0, 40.0], None)
        shrugged = prepared.points.copy()
        shrugged[:, 2] += 40.0
        moved_up = shoulder_marker(parts, side, shrugged, anchor + [0.0, 0.0, 40.0], None)
        assert raised[2] == pytest.approx(marker[2] + 40.0)
        assert moved_up[0] == pytest.approx(marker[0], abs=0.5)  # same body, same band
        assert side * (raised[0] - marker[0]) < -2.0  # higher up the shoulder is narrower


def test_arm_radius_and_limb_centre_of_a_whole_and_a_front_half_tube():
    from geomark.solid.joints import arm_radius, limb_centre

    rng = np.random.default_rng(0)
    start, stop = [200.0, 0.0, 1300.0], [350.0, -60.0, 900.0]  # out, forwards, down
    for arc in (2 * np.pi, np.pi):
        tube = _tube_along(start, stop, 35.0, 6000, rng, arc=arc)
        line, _ = centre_line(tube)
        assert arm_radius(tube, line) == pytest.approx(35.0, abs=4.0)
        middle = line[len(line) // 2]
        centre = limb_centre(tube, line, middle, 35.0)
        # on the tube's axis, wherever the line's points lie (the mean of a
        # front half is 2r/pi in front of it)
        axis = np.subtract(stop, start) / np.linalg.norm(np.subtract(stop, start))
        off = centre - start - ((centre - start) @ axis) * axis
        assert np.linalg.norm(off) < 5.0


def test_a_limb_beyond_a_crease_keeps_only_its_own_depth():
    from geomark.solid.parts import _round_limb

    rng = np.random.default_rng(1)
    # a forearm section (80 mm wide) beside the hip, with the buttock's side
    # (x 20-60 mm beyond the crease, 300 mm deep) behind it
    arm = np.column_stack([rng.uniform(0, 80, 300), rng.uniform(-40, 40, 300)])
    hip = np.column_stack([rng.uniform(0, 40, 300), rng.uniform(40, 300, 300)])
    keep = _round_limb(np.concatenate([arm, hip]), 1, 100.0)
    assert keep[:300].mean() > 0.95 and keep[300:].mean() < 0.1
    assert _round_limb(arm, 1, 100.0).all()  # a round section is kept whole
    # a hand hanging palm in: 30 mm wide, 95 mm deep, kept whole too
    hand = np.column_stack([rng.uniform(0, 30, 300), rng.uniform(-50, 45, 300)])
    assert _round_limb(hand, 1, 100.0).all()


# --- the method -----------------------------------------------------------


def test_geomark_is_the_default_and_registered():
    assert DEFAULT_METHOD == "geomark"
    assert METHODS["geomark"].estimator is Geomark


def test_a_sample_scan_against_its_landmark_truth(sample):
    scan, truth = sample
    markers, stages = estimate_markers(scan, rng=0, return_stages=True)
    assert isinstance(stages, SolidStages) and markers.method == "geomark"
    errors = dict(zip(MARKER_NAMES, marker_errors(markers, truth)))
    assert all(e < 40.0 for e in errors.values()), errors
    assert np.mean(list(errors.values())) < 25.0
    assert not any(markers.flags.values())
    assert set(stages.seconds) == {"preprocess", "parts", "joints", "check"}


def test_the_same_seed_gives_the_same_markers(sample):
    scan, _ = sample
    a = estimate_markers(scan, rng=3).to_array()
    b = estimate_markers(scan, rng=3).to_array()
    np.testing.assert_array_equal(a, b)


def test_markers_come_back_in_the_input_frame_and_units(sample):
    scan, truth = sample
    turn = np.deg2rad(70.0)
    rotation = np.array(
        [[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]]
    )
    moved = Scan(scan.points @ rotation.T / 1000.0, name="turned")
    markers = estimate_markers(moved, rng=0)
    assert markers.units == "m"
    back = markers.to_array() * 1000.0 @ rotation  # undo the turn and the units
    errors = np.linalg.norm(back - truth.to_array(), axis=1)
    assert np.all(errors < 45.0), dict(zip(MARKER_NAMES, errors.round(1)))


def test_a_single_front_view_still_gives_every_marker(sample):
    scan, truth = sample
    points = scan.points
    # what a camera in front sees: per 8 mm cell of the coronal plane, the front-most point
    cells = np.floor(points[:, [0, 2]] / 8.0).astype(np.int64)
    order = np.lexsort((points[:, 1], cells[:, 1], cells[:, 0]))
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(np.diff(cells[order], axis=0) != 0, axis=1)
    front = points[order[first]]
    markers = estimate_markers(front, rng=0)
    errors = marker_errors(markers, truth)
    assert np.all(np.isfinite(errors))
    assert errors.mean() < 35.0, dict(zip(MARKER_NAMES, errors.round(1)))


def test_a_single_views_ankles_go_further_back_than_its_knees(sample_parts, monkeypatch):
    # the front halves of the sections are centred in front of the axis, the
    # ankles' more so (tune and report: 5 mm more, after the knees' offset)
    from geomark.solid import joints
    from geomark.solid.joints import ANKLE_READ

    # the knees read at the same height both ways (a single view's knee
    # height weighs its bend differently: test_the_knee_is_placed_between_...)
    monkeypatch.setattr(joints, "SINGLE_VIEW_KNEE", (joints.KNEE_BEND_WEIGHT, 0.0))
    prepared, parts = sample_parts
    all_round, _ = joint_markers(parts, prepared.points)
    front, _ = joint_markers(dataclasses.replace(parts, all_round=False), prepared.points)
    h = prepared.stature
    for joint in ("ankle", "knee"):
        for side, name in ((1, "left"), (-1, "right")):
            i = MARKER_NAMES.index(f"{name}_{joint}")
            leg = parts.legs[side]
            read = all_round[i, 2] + (ANKLE_READ * h if joint == "ankle" else 0.0)
            radius = np.median(leg[np.abs(leg[:, 0] - read) <= 0.02 * h, 3])
            back = (front[i, 1] - all_round[i, 1]) / radius
            assert np.allclose(front[i, [0, 2]], all_round[i, [0, 2]])
            assert (0.3 < back < 0.4) if joint == "ankle" else (0.1 < back < 0.3), (
                name,
                joint,
                back,
            )


def test_a_single_views_shoulders_and_wrists_are_moved_out(sample_parts, monkeypatch):
    # seen from the front the shoulders came out too near the midline and
    # low, the wrists too near it and in front (tune's single views)
    from geomark.solid import joints

    prepared, parts = sample_parts
    front = dataclasses.replace(parts, all_round=False)
    shift = joints.SINGLE_VIEW_SHIFT
    moved = {f"{s}_{j}" for s in ("left", "right") for j in shift}
    shifted = {
        view: joint_markers(p, prepared.points)[0] for view, p in (("all", parts), ("one", front))
    }
    monkeypatch.setattr(joints, "SINGLE_VIEW_SHIFT", {})
    plain = {
        view: joint_markers(p, prepared.points)[0] for view, p in (("all", parts), ("one", front))
    }
    np.testing.assert_array_equal(shifted["all"], plain["all"])
    h = prepared.stature
    for i, name in enumerate(MARKER_NAMES):
        if name not in moved:
            np.testing.assert_array_equal(shifted["one"][i], plain["one"][i])
            continue
        side, joint = name.split("_")
        out, back, up = (
            (shifted["one"][i] - plain["one"][i]) / h * [1 if side == "left" else -1, 1, 1]
        )
        np.testing.assert_allclose([out, back, up], shift[joint])
        assert out > 0.003


def test_an_arm_too_short_to_follow_is_inferred_straight_below_the_shoulder(sample_parts):
    prepared, parts = sample_parts
    stump = parts.arms[1][parts.arms[1][:, 2] > 0.72 * prepared.stature]  # the upper arm's top
    short = dataclasses.replace(parts, arms={1: stump, -1: parts.arms[-1]})
    markers, flags = joint_markers(short, prepared.points)
    for joint in ("elbow", "wrist"):
        assert FLAG_INFERRED in flags[f"left_{joint}"]
        assert FLAG_INFERRED not in flags[f"right_{joint}"]
    shoulder, elbow, wrist = (
        markers[MARKER_NAMES.index(f"left_{j}")] for j in ("shoulder", "elbow", "wrist")
    )
    assert shoulder[2] > elbow[2] > wrist[2]
    np.testing.assert_allclose(elbow[:2], shoulder[:2], atol=1e-9)


def test_an_arm_seen_only_at_its_top_and_its_hand_has_an_inferred_elbow(sample_parts):
    # a sparse single view: a few points on the top of the shoulder and a
    # few on the hand far below, nothing between (report subject 56)
    prepared, parts = sample_parts
    h = prepared.stature
    shoulder = joint_markers(parts, prepared.points)[0][MARKER_NAMES.index("left_shoulder")]
    top = shoulder + np.column_stack([np.linspace(-100, 0, 30), np.zeros(30), np.full(30, 30.0)])
    hand = shoulder + np.column_stack(
        [np.linspace(-10, 40, 20), np.zeros(20), np.full(20, -0.3 * h)]
    )
    two_bits = dataclasses.replace(parts, arms={1: np.concatenate([top, hand]), -1: parts.arms[-1]})
    markers, flags = joint_markers(two_bits, prepared.points)
    assert FLAG_INFERRED in flags["left_elbow"] and FLAG_INFERRED in flags["left_wrist"]
    elbow = markers[MARKER_NAMES.index("left_elbow")]
    assert elbow[2] < shoulder[2] - 0.1 * h  # below the shoulder, not on its top


def test_an_arm_seen_only_below_its_elbow_has_an_inferred_elbow(sample_parts):
    from geomark.solid.joints import UPPER_ARM

    prepared, parts = sample_parts
    markers, flags = joint_markers(parts, prepared.points)
    assert not flags["left_elbow"]
    shoulder = markers[MARKER_NAMES.index("left_shoulder")]
    # the upper arm lost in the trunk (a heavy body, the arm against its side):
    # the arm's points start 20 mm beyond the elbow's distance from the shoulder
    arm = parts.arms[1]
    lower = arm[np.linalg.norm(arm - shoulder, axis=1) > UPPER_ARM * prepared.stature + 20.0]
    _, flags = joint_markers(
        dataclasses.replace(parts, arms={1: lower, -1: parts.arms[-1]}), prepared.points
    )
    assert FLAG_INFERRED in flags["left_elbow"]
    assert FLAG_INFERRED not in flags["left_wrist"]  # the forearm itself was seen
    assert not flags["right_elbow"]


def test_wrist_and_elbow_follow_the_fingertips(sample_parts):
    from geomark.solid.joints import arm_centre_line

    prepared, parts = sample_parts
    before, _ = joint_markers(parts, prepared.points)
    arm = parts.arms[1]
    _, line, _ = arm_centre_line(arm, prepared.stature)
    tip = line[-1]
    u = (line[-1] - line[-4]) / np.linalg.norm(line[-1] - line[-4])
    # the fingers 30 mm longer: the last 40 mm of the hand copied 30 mm on
    end = arm[(arm - tip) @ u > -40.0]
    longer = dataclasses.replace(
        parts, arms={1: np.concatenate([arm, end + 30.0 * u]), -1: parts.arms[-1]}
    )
    after, _ = joint_markers(longer, prepared.points)
    i = MARKER_NAMES.index("left_wrist")
    # the wrist from the elbow stays; weighed with the fingertips' (0.7) it moves ~21 mm
    assert 12.0 < (after[i] - before[i]) @ u < 28.0
    # the elbow a forearm back from that wrist is weighed in (0.3) too
    j = MARKER_NAMES.index("left_elbow")
    assert 1.5 < (after[j] - before[j]) @ u < 15.0


def test_a_wrist_whose_fingertips_disagree_with_its_elbow_keeps_its_place_and_is_flagged(
    sample_parts,
):
    from geomark.solid.joints import AGREE, arm_centre_line

    prepared, parts = sample_parts
    before, flags = joint_markers(parts, prepared.points)
    assert FLAG_CUES_DISAGREE not in flags["left_wrist"]
    arm = parts.arms[1]
    _, line, _ = arm_centre_line(arm, prepared.stature)
    u = (line[-1] - line[-4]) / np.linalg.norm(line[-1] - line[-4])
    # the hand drawn out by more than AGREE: the last 40 mm copied on in 30 mm steps
    end = arm[(arm - line[-1]) @ u > -40.0]
    reach = 30.0 * np.ceil(AGREE * prepared.stature / 30.0 + 1)
    drawn_out = [end + step * u for step in np.arange(30.0, reach + 1.0, 30.0)]
    longer = dataclasses.replace(
        parts, arms={1: np.concatenate([arm, *drawn_out]), -1: parts.arms[-1]}
    )
    after, flags = joint_markers(longer, prepared.points)
    i = MARKER_NAMES.index("left_wrist")
    assert FLAG_CUES_DISAGREE in flags["left_wrist"]
    # the wrist a forearm from the elbow stands, no longer weighed with the
    # fingertips': not pulled after them (they moved on by over AGREE)
    assert (after[i] - before[i]) @ u < 0.0
    assert not flags["left_elbow"] and not flags["right_wrist"]


def _bent_arm(parts, points, short, rng):
    """The sample's left arm replaced by tubes: an upper arm hanging down to
    an elbow ``short`` mm nearer the chain's anchor than UPPER_ARM, a forearm
    and hand held forwards (15 degrees down). Returns the parts, elbow and wrist."""
    from geomark.solid.joints import FOREARM, HAND_LENGTH, UPPER_ARM, arm_line

    h = parts.stature
    top = parts.arms[1][np.argmax(parts.arms[1][:, 2])]
    fore = np.array([0.0, -np.cos(np.radians(15.0)), -np.sin(np.radians(15.0))])

    def arm(elbow):
        wrist = elbow + FOREARM * h * fore
        cloud = np.concatenate([
            _tube_along([elbow[0], elbow[1], top[2]], elbow, 0.02 * h, 6000, rng),
            _tube_along(elbow, wrist, 0.016 * h, 6000, rng),
            _tube_along(wrist, wrist + HAND_LENGTH * h * fore, 0.012 * h, 2500, rng),
        ])  # fmt: skip
        return dataclasses.replace(parts, arms={1: cloud, -1: parts.arms[-1]}), wrist

    # the anchor comes from the trunk and the upper arm's angle: the same
    # for any elbow on the upper arm's vertical
    anchor = arm_line(arm(top - [0.0, 0.0, 300.0])[0], 1, points).anchor
    reach = UPPER_ARM * h - short
    elbow = top.copy()
    elbow[2] = anchor[2] - np.sqrt(reach**2 - np.sum((top - anchor)[:2] ** 2))
    bent, wrist = arm(elbow)
    return bent, elbow, wrist


@pytest.mark.parametrize("short", [20.0, 30.0])
def test_an_elbow_bent_at_a_right_angle_is_placed_at_the_bend(sample_parts, short, monkeypatch):
    from geomark.solid import joints

    prepared, parts = sample_parts
    bent, elbow, wrist = _bent_arm(parts, prepared.points, short, np.random.default_rng(5))
    _, found_elbow, found_wrist, flags = joints.arm_joints(bent, 1, prepared.points)
    # both cues' lengths fit best at the bend: each misses along its own limb
    assert np.linalg.norm(found_elbow - elbow) < 20.0
    assert np.linalg.norm(found_wrist - wrist) < 20.0
    assert not flags
    # an upper arm's length from the anchor alone reaches sqrt(2 L d) down
    # the forearm (90-115 mm), and the wrist a forearm on from there
    monkeypatch.setattr(joints, "ELBOW_BEND", 180.0)
    _, straight_elbow, straight_wrist, flags = joints.arm_joints(bent, 1, prepared.points)
    assert np.linalg.norm(straight_elbow - elbow) > 60.0
    assert np.linalg.norm(straight_wrist - wrist) > 60.0
    assert flags["wrist"] == (FLAG_CUES_DISAGREE,)


def test_the_bent_elbow_is_the_bend_of_a_line_and_none_of_a_straight_one():
    from geomark.solid.joints import FOREARM, HAND_LENGTH, UPPER_ARM, _bent_elbow

    h = 1700.0
    upper, fore, hand = UPPER_ARM * h, FOREARM * h, HAND_LENGTH * h

    def polyline(*corners):
        parts = [np.linspace(a, b, 30, endpoint=False) for a, b in zip(corners[:-1], corners[1:])]
        line = np.concatenate([*parts, [corners[-1]]])
        return line, _path_lengths(line)

    anchor = np.array([0.0, 0.0, 1400.0])
    # the line starts 40 mm under the anchor; the elbow 20 mm short of an upper arm
    start, elbow = anchor - [0, 0, 40.0], anchor - [0, 0, upper - 20.0]
    wrist = elbow - [0, fore, 0]
    line, along = polyline(start, elbow, wrist - [0, hand, 0])
    at = _bent_elbow(line, along, anchor, along[-1] - hand, h)
    assert abs(at - (upper - 20.0 - 40.0)) < 5.0  # the bend, not 90 mm down the forearm
    # a straight arm is left to the weighing of path lengths
    line, along = polyline(start, anchor - [0, 0, upper + fore + hand])
    assert _bent_elbow(line, along, anchor, along[-1] - hand, h) is None
    # and so is a bent one whose hand (lost short of its end) lies nowhere
    # near a forearm from a point an upper arm from the anchor
    short = elbow - [0, 0.4 * fore, 0]
    line, along = polyline(start, elbow, short - [0, hand, 0])
    assert _bent_elbow(line, along, anchor, along[-1] - hand, h) is None


def test_a_piece_of_the_thigh_beyond_the_hand_does_not_move_the_wrist(sample_parts):
    from geomark.solid.joints import HAND_LENGTH, arm_centre_line, arm_line

    prepared, parts = sample_parts
    h = prepared.stature
    before, flags = joint_markers(parts, prepared.points)
    arm = parts.arms[1]
    _, line, _ = arm_centre_line(arm, h)
    # a slab of the thigh's side, a hand and a half below and behind the
    # fingertips; small (3 %), so the line samples the arm's own points as before
    rng = np.random.default_rng(3)
    piece = (
        line[-1]
        + np.array([0.0, 60.0, -1.5 * HAND_LENGTH * h])
        + rng.uniform([-30.0, -40.0, -15.0], [30.0, 40.0, 15.0], (len(arm) // 30, 3))
    )
    with_thigh = dataclasses.replace(
        parts, arms={1: np.concatenate([arm, piece]), -1: parts.arms[-1]}
    )
    _, reaching = arm_centre_line(with_thigh.arms[1], h)[:2]
    assert np.linalg.norm(reaching[-1] - piece.mean(axis=0)) < 60.0  # the line does run on to it
    # ... and the line the joints read stops at the hand
    read = arm_line(with_thigh, 1, prepared.points).line
    np.testing.assert_allclose(read[-1], line[-1], atol=1.0)
    after, after_flags = joint_markers(with_thigh, prepared.points)
    for name in ("left_elbow", "left_wrist"):
        i = MARKER_NAMES.index(name)
        assert np.linalg.norm(after[i] - before[i]) < 1.0
        assert after_flags[name] == flags[name]


def test_runs_of_the_arms_line_on_the_trunks_surface_are_dropped():
    from geomark.solid.joints import TRUNK_RUN, UPPER_ARM, _off_the_trunk

    h, rng = 1700.0, np.random.default_rng(11)
    # the trunk's side: a wall at x = 0; the arm hangs against it (x 35, r 35)
    wy, wz = np.meshgrid(np.arange(-150.0, 150.0, 5.0), np.arange(300.0, 1400.0, 5.0))
    trunk = np.column_stack([np.zeros(wy.size), wy.ravel(), wz.ravel()])
    arm = _tube_along([35.0, 0.0, 1400.0], [35.0, 0.0, 600.0], 35.0, 20000, rng)
    # a slab of the wall taken with the arm, from behind the arm back to y = 150
    strip = trunk[(trunk[:, 2] >= 700.0) & (trunk[:, 2] < 710.0) & (trunk[:, 1] > 60.0)]
    down = np.column_stack([np.full(40, 35.0), np.zeros(40), np.linspace(1400.0, 615.0, 40)])
    # the line runs down the arm, out along the strip and back (a jump) to the arm
    out = np.column_stack([np.full(5, 2.0), np.linspace(80.0, 140.0, 5), np.full(5, 705.0)])
    k = int(np.searchsorted(-down[:, 2], -705.0))
    line = np.concatenate([down[:k], out, down[k:]])
    along = _path_lengths(line)
    cloud = np.concatenate([arm, strip])
    kept_cloud, kept_line, kept_along = _off_the_trunk(cloud, line, along, trunk, h)
    # the strip's five line points go, and its points with them; the arm,
    # touching the wall along its whole length, keeps every one of its own
    np.testing.assert_array_equal(kept_line, down)
    assert len(kept_cloud) == len(arm)
    np.testing.assert_array_equal(kept_cloud, arm)
    # the path lengths beyond step straight across where the strip was
    chord = _path_lengths(down)
    np.testing.assert_allclose(kept_along, chord, atol=1e-9)
    # shorter runs stay (a forearm pressed against the wall for a step or
    # two), and so does a run within an upper arm of the line's start
    short = np.concatenate([down[:k], out[: TRUNK_RUN - 1], down[k:]])
    short_along = _path_lengths(short)
    assert len(_off_the_trunk(cloud, short, short_along, trunk, h)[1]) == len(short)
    early = along - along[k] + 0.5 * UPPER_ARM * h
    assert len(_off_the_trunk(cloud, line, early, trunk, h)[1]) == len(line)
    # beyond the upper arm the line holds none of the arm's points: left as it is
    top = arm[arm[:, 2] > 1300.0]
    unchanged = _off_the_trunk(top, line, along, trunk, h)
    assert len(unchanged[0]) == len(top) and len(unchanged[1]) == len(line)


def test_a_strip_of_the_hip_taken_with_the_forearm_does_not_move_the_wrist(sample_parts):
    from geomark.solid.joints import arm_centre_line, arm_line

    prepared, parts = sample_parts
    h = prepared.stature
    _, line, _ = arm_centre_line(parts.arms[1], h)
    # the forearm lies against a hip (a wall of the trunk just behind it) and
    # is not seen for 120 mm of its length there; the slabs give the arm a
    # strip of that wall, one slab high, where it was last seen
    wrist = joint_markers(parts, prepared.points)[0][MARKER_NAMES.index("left_wrist")]
    at = line[np.argmin(np.abs(line[:, 2] - (wrist[2] + 0.06 * h)))]
    arm = parts.arms[1]
    hidden = (arm[:, 2] < at[2]) & (arm[:, 2] > at[2] - 120.0)
    wy, wz = np.meshgrid(np.arange(at[1] + 30.0, at[1] + 200.0, 4.0), np.arange(-80.0, 80.0, 4.0))
    wall = np.column_stack([np.full(wy.size, at[0]), wy.ravel(), at[2] + wz.ravel()])
    strip = (wall[:, 2] >= at[2]) & (wall[:, 2] < at[2] + 10.0)
    unseen = dataclasses.replace(
        parts, arms={1: arm[~hidden], -1: parts.arms[-1]},
        torso=np.concatenate([parts.torso, wall[~strip]]),
    )  # fmt: skip
    with_strip = dataclasses.replace(
        unseen, arms={1: np.concatenate([arm[~hidden], wall[strip]]), -1: parts.arms[-1]}
    )
    # the line does run out along the strip ...
    _, reaching = arm_centre_line(with_strip.arms[1], h)[:2]
    assert (cKDTree(wall[strip]).query(reaching)[0] < 5.0).sum() >= 4
    # ... and the line the joints read does not (without the step the wrist
    # went to the strip's end, 110 mm off)
    read = arm_line(with_strip, 1, prepared.points).line
    assert cKDTree(wall[strip]).query(read)[0].min() > 20.0
    before, flags = joint_markers(unseen, prepared.points)
    after, after_flags = joint_markers(with_strip, prepared.points)
    for name, within in (("left_elbow", 3.0), ("left_wrist", 20.0)):
        j = MARKER_NAMES.index(name)
        assert np.linalg.norm(after[j] - before[j]) < within
        assert after_flags[name] == flags[name]


def test_hips_follow_the_thighs_not_the_trunks_midline(sample_parts):
    from geomark.solid.joints import hip_centre

    prepared, parts = sample_parts
    h = prepared.stature
    z = 0.5 * h
    # the pelvis and legs moved 30 mm sideways under the trunk, whose midline
    # is read higher up (a lean above the pelvis): the hips go with them
    torso = parts.torso.copy()
    torso[torso[:, 2] < 0.6 * h, 0] += 30.0
    legs = {side: leg + [0.0, 30.0, 0.0, 0.0] for side, leg in parts.legs.items()}
    moved_under = dataclasses.replace(parts, torso=torso, legs=legs)
    # the trunk's midline moved 30 mm, the pelvis and legs where they were
    midline_moved = dataclasses.replace(parts, midline=parts.midline + 30.0)
    for all_round in (True, False):  # a single view's hip band carries the hands too
        view = dataclasses.replace(parts, all_round=all_round)
        for side in (1, -1):
            at = hip_centre(view, side, z)[0]
            under = hip_centre(dataclasses.replace(moved_under, all_round=all_round), side, z)[0]
            assert under - at == pytest.approx(30.0, abs=3.0)  # not 0.42 x 30
            above = hip_centre(dataclasses.replace(midline_moved, all_round=all_round), side, z)
            assert above[0] == pytest.approx(at, abs=0.5)


def test_stray_returns_above_an_arm_do_not_start_its_centre_line(sample_parts):
    prepared, parts = sample_parts
    before, _ = joint_markers(parts, prepared.points)
    arm = parts.arms[1]
    top = arm[np.argmax(arm[:, 2])]
    # three returns above the arm's top, 150 mm in towards the midline and
    # 250 mm behind it: further from the shoulder than the elbow is
    strays = top + np.array([[-150.0, 250.0, 40.0], [-152.0, 252.0, 41.0], [-149.0, 249.0, 39.0]])
    stray = dataclasses.replace(parts, arms={1: np.concatenate([strays, arm]), -1: parts.arms[-1]})
    after, _ = joint_markers(stray, prepared.points)
    for joint in ("elbow", "wrist"):
        i = MARKER_NAMES.index(f"left_{joint}")
        assert np.linalg.norm(after[i] - before[i]) < 1.0


def test_a_forearm_not_followed_gives_an_inferred_wrist_only(sample_parts):
    prepared, parts = sample_parts
    h = prepared.stature
    # the arm cut off half way down the forearm: the upper arm is followed,
    # the forearm not far enough
    elbow_z = joint_markers(parts, prepared.points)[0][MARKER_NAMES.index("left_elbow")][2]
    upper = parts.arms[1][parts.arms[1][:, 2] > elbow_z - 0.09 * h]
    short = dataclasses.replace(parts, arms={1: upper, -1: parts.arms[-1]})
    markers, flags = joint_markers(short, prepared.points)
    assert FLAG_INFERRED in flags["left_wrist"] and FLAG_INFERRED not in flags["left_elbow"]
    assert not flags["right_wrist"]
    elbow, wrist = (markers[MARKER_NAMES.index(f"left_{j}")] for j in ("elbow", "wrist"))
    np.testing.assert_allclose(wrist[:2], elbow[:2], atol=1e-9)
    assert elbow[2] - wrist[2] == pytest.approx(0.179 * h)


def test_a_forearm_seen_short_of_its_length_carries_the_wrist_on_along_it(sample_parts):
    from geomark.solid.joints import arm_centre_line

    prepared, parts = sample_parts
    h = prepared.stature
    before, _ = joint_markers(parts, prepared.points)
    elbow, wrist = (before[MARKER_NAMES.index(f"left_{j}")] for j in ("elbow", "wrist"))
    # the arm cut off at 0.9 of the way from its elbow to its wrist, and the
    # last of it (the cut's slab) moved 60 mm in towards the body: the end of
    # a forearm lost against the hip, where the line turns off the arm
    arm = parts.arms[1]
    cut_z = elbow[2] - 0.9 * (elbow[2] - wrist[2])
    kept = arm[arm[:, 2] > cut_z].copy()
    kept[kept[:, 2] < cut_z + 15.0, 0] -= 60.0
    short = dataclasses.replace(parts, arms={1: kept, -1: parts.arms[-1]})
    markers, flags = joint_markers(short, prepared.points)
    assert FLAG_INFERRED in flags["left_wrist"] and not flags["left_elbow"]
    moved = markers[MARKER_NAMES.index("left_wrist")]
    # near the whole arm's wrist, not at the line's turned-off end (111 mm from it)
    end = arm_centre_line(kept, h)[1][-1]
    assert np.linalg.norm(moved - wrist) < 0.025 * h < 0.5 * np.linalg.norm(end - wrist)


@pytest.mark.parametrize(
    "unseen",
    [(0.3, 0.8), (0.75, 1.12)],
    ids=["the forearm's middle", "round the wrist, the hand seen beyond"],
)
def test_a_wrist_beyond_or_across_a_gap_in_the_forearm_is_flagged(sample_parts, unseen):
    prepared, parts = sample_parts
    markers, flags = joint_markers(parts, prepared.points)
    assert not flags["left_wrist"]
    elbow, wrist = (markers[MARKER_NAMES.index(f"left_{j}")] for j in ("elbow", "wrist"))
    # a stretch of the forearm not seen (the middle: the yardstick's "forearm"
    # case), as fractions of the way from the elbow to the wrist
    arm = parts.arms[1]
    t = (arm - elbow) @ (wrist - elbow) / np.sum((wrist - elbow) ** 2)
    off = np.linalg.norm(arm - elbow - np.clip(t, 0, 1)[:, None] * (wrist - elbow), axis=1)
    cut = dataclasses.replace(
        parts, arms={1: arm[~((t > unseen[0]) & (t < unseen[1]) & (off < 60))], -1: parts.arms[-1]}
    )
    _, flags = joint_markers(cut, prepared.points)
    assert FLAG_INFERRED in flags["left_wrist"] and FLAG_INFERRED not in flags["left_elbow"]
    assert not flags["right_wrist"]


@pytest.fixture(scope="module")
def plain_error():
    body = make_body(30_000, rng=3)
    return marker_errors(estimate_markers(body.points, rng=0), body.truth)


def test_another_body_model_sparsely_strewn(plain_error):
    # geomark.synth.procedural: capsules, not anny, 30 000 random surface points;
    # its limbs have their own proportions, so the bound is looser than on anny
    assert np.all(plain_error < 80.0), dict(zip(MARKER_NAMES, plain_error.round(1)))
    assert plain_error.mean() < 40.0


@pytest.mark.parametrize(
    "case",
    [{"noise": 3.0, "outliers": 0.01}, {"yaw": 40.0}, {"units": "m"}, {"arm_abduction": 35.0}],
    ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()),
)
def test_robust_to_scan_conditions(case, plain_error):
    body = make_body(30_000, rng=3, **case)
    markers = estimate_markers(body.points, rng=0)
    errors = marker_errors(markers, body.truth)
    assert markers.units == body.truth.units
    assert np.all(np.isfinite(markers.to_array()))
    # the conditions cost little beyond the plain body's own error
    assert errors.mean() < 1.25 * plain_error.mean() + 5.0, dict(zip(MARKER_NAMES, errors.round(1)))
    assert np.all(errors < 100.0), dict(zip(MARKER_NAMES, errors.round(1)))


def _leaning(points, h, midline, degrees):
    """The points with everything above 0.58 of stature turned ``degrees``
    (towards +x) about the pelvis' middle, blended to nothing at 0.50: a
    trunk leaning sideways over its pelvis."""
    from geomark.solid.joints import LEAN_PELVIS, _turned

    pivot = np.array([midline, LEAN_PELVIS * h])
    share = np.clip((points[:, 2] / h - 0.50) / 0.08, 0.0, 1.0)
    out = points.copy()
    for s in np.unique(share):
        rows = share == s
        out[rows] = _turned(points[rows], np.radians(degrees) * s, pivot)
    return out, pivot


@pytest.mark.parametrize("degrees", [4.0, -4.0])
def test_a_leaning_trunks_shoulders_turn_with_it(sample_parts, degrees, monkeypatch):
    from geomark.solid import joints

    prepared, parts = sample_parts
    h = prepared.stature
    upright, _ = joints.joint_markers(parts, prepared.points)
    angle, _ = joints.trunk_lean(parts)
    assert abs(np.degrees(angle)) < 1.0  # the coached sample stands upright
    leaning, pivot = _leaning(prepared.points, h, parts.midline, degrees)
    leant_parts = find_parts(leaning, h)
    angle, _ = joints.trunk_lean(leant_parts)
    assert np.degrees(angle) == pytest.approx(degrees, abs=1.0)
    shoulders = [MARKER_NAMES.index(n) for n in ("left_shoulder", "right_shoulder")]
    expected = joints._turned(upright[shoulders], np.radians(degrees), pivot)
    leant, _ = joints.joint_markers(leant_parts, leaning)
    # read on the trunk turned back upright, the markers turn with the trunk
    # in the frontal plane (their depth is the acromion's, a point of the scan)
    frontal = [0, 2]
    assert np.abs(leant[shoulders] - expected)[:, frontal].max() < 3.0
    # read on the leaning trunk as it stands, they do not
    monkeypatch.setattr(joints, "trunk_lean", lambda parts: (0.0, pivot))
    as_it_stands, _ = joints.joint_markers(leant_parts, leaning)
    assert np.abs(as_it_stands[shoulders] - expected)[:, frontal].max() > 5.0


@pytest.mark.parametrize("degrees", [25.0, -25.0])
def test_a_single_views_turned_head_is_placed_between_its_sphere_and_outline(degrees):
    from geomark.solid.joints import head_centre
    from geomark.solid.parts import Parts
    from geomark.solid.sections import sphere_fit

    h = 1700.0
    rng = np.random.default_rng(7)
    # a head longer than it is wide, turned about the vertical, seen from the
    # front (the camera at -y): the sphere fitted to the face it shows moves
    # the way the face turns, its outline does not
    unit = rng.normal(size=(20000, 3))
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)
    axes = np.array([75.0, 95.0, 105.0])
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    surface, normals = (unit * axes) @ turn.T, (unit / axes) @ turn.T
    seen = normals[:, 1] < -0.05 * np.linalg.norm(normals, axis=1)
    head = surface[seen] + [0.0, 0.0, 1610.0]
    neck = _tube((0.0, 0.0), (55.0, 55.0), 1450.0, 1540.0)
    points = np.concatenate([neck[neck[:, 1] < 0.0], head[head[:, 2] > 1540.0]])

    def marker(all_round):
        parts = Parts(h, 0.0, 0.45 * h, 1450.0, all_round, {}, {}, points, np.empty((0, 3)))
        return head_centre(parts)

    sphere_x = sphere_fit(points)[0][0]
    assert abs(sphere_x) > 8.0  # the face's sphere is carried across by the turn
    # a single view's marker lies halfway to the outline's middle (here the
    # head's own middle, x = 0)
    assert abs(marker(False)[0]) <= 0.5 * abs(sphere_x) + 1.0
    # an all-round scan's sphere is the whole head's: it is not moved across
    assert abs(marker(True)[0]) > abs(marker(False)[0]) + 4.0


def test_a_spread_legs_ankle_is_carried_down_the_shanks_slope():
    from geomark.solid.joints import ANKLE_HEIGHT, ANKLE_READ, _leg_joint

    h = 1700.0
    z = np.arange(0.02, 0.30, 0.004) * h
    ankle_z = ANKLE_HEIGHT * h
    for slope in (0.0, 0.12, -0.12):  # the shank leaning out or in, 7 degrees
        # sections (z, x, y, radius) of a straight shank through x = 100 at the ankle
        x = 100.0 + slope * (z - ankle_z)
        leg = np.column_stack([z, x, np.full_like(z, 20.0), np.full_like(z, 40.0)])
        joint = _leg_joint(leg, ankle_z, ANKLE_READ * h, 0.0, h)
        # read ANKLE_READ higher up (7 mm across at this slope), placed where
        # the shank's axis meets the ankle's height
        np.testing.assert_allclose(joint, [100.0, 20.0, ankle_z], atol=0.5)
        # a knee is read at its own height: nothing to carry
        knee = _leg_joint(leg, 0.29 * h, 0.0, 0.0, h)
        assert knee[0] == pytest.approx(np.median(x[np.abs(z - 0.29 * h) <= 0.02 * h]))
