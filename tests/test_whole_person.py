"""One whole standing person, or a clear answer: two people, cut scans, large floors."""

import json

import numpy as np
import pytest
from generic import SAMPLES, rotation_z

from geomark import NotAHumanScanError, prepare_scan, read_scan
from geomark.preprocess import check_whole_person, detect_units

STEMS = [f"subject_{k:03d}" for k in range(6)]


@pytest.fixture(scope="module")
def samples():
    """Per stem: the full scan (mm, CAESAR frame), a 20k subsample, and its truth file."""
    out = {}
    for k, stem in enumerate(STEMS):
        points = read_scan(SAMPLES / f"{stem}.ply").points
        pick = np.random.default_rng(k).choice(len(points), 20_000, replace=False)
        out[stem] = (
            points,
            points[np.sort(pick)],
            json.loads((SAMPLES / f"{stem}.json").read_text()),
        )
    return out


def _tube(start, stop, radius, n, rng):
    t, angle = rng.uniform(0, 1, n), rng.uniform(0, 2 * np.pi, n)
    axis = np.asarray(start) + t[:, None] * (np.asarray(stop) - np.asarray(start))
    return axis + radius * np.column_stack([np.cos(angle), np.sin(angle), np.zeros(n)])


def test_an_arm_held_far_out_is_not_a_second_person():
    from geomark.preprocess import _by_height, _check_one_body

    rng = np.random.default_rng(0)
    trunk = _tube([0, 0, 0], [0, 0, 1700], 150.0, 40_000, rng)
    # an arm from the shoulder out and down across chest height (0.75 of
    # stature), its section there 400 mm from the trunk's: joined above
    arm = _tube([150, 0, 1450], [650, 0, 1150], 45.0, 8_000, rng)
    _check_one_body(_by_height(np.concatenate([trunk, arm])), 1700.0)
    # the same piece standing apart is a second body
    apart = _tube([550, 0, 1150], [650, 0, 1400], 45.0, 8_000, rng)
    with pytest.raises(NotAHumanScanError, match="separate bodies"):
        _check_one_body(_by_height(np.concatenate([trunk, apart])), 1700.0)


def rotation_x(degrees):
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def room_floor(z, rng, side=3000.0, n_side=250):
    """A dense square floor (``side`` mm, ~12 mm spacing, 1 mm noise) at height ``z``."""
    grid = (np.arange(n_side) + 0.5) / n_side * side - side / 2
    xy = np.stack(np.meshgrid(grid, grid), -1).reshape(-1, 2)
    xy += rng.uniform(-5.0, 5.0, xy.shape)
    return np.c_[xy, z + rng.normal(0.0, 1.0, len(xy))]


@pytest.mark.parametrize("stem", ["subject_000", "subject_003"])
@pytest.mark.parametrize(
    "offset",
    [(600.0, 0.0), (800.0, 0.0), (0.0, 400.0), (0.0, 600.0)],
    ids=["side_600", "side_800", "behind_400", "behind_600"],
)
def test_two_people_are_refused(samples, stem, offset):
    _, sub, _ = samples[stem]
    pair = np.concatenate([sub, sub + [*offset, 0.0]])
    with pytest.raises(NotAHumanScanError, match="separate bodies") as caught:
        prepare_scan(pair, rng=0)
    message = str(caught.value)
    assert "two people?" in message
    # the distance reported is that of the two heads (or chests)
    apart = float(message.split("bodies ")[1].split(" mm")[0])
    assert apart == pytest.approx(np.hypot(*offset), abs=30.0)


@pytest.mark.parametrize("stem", ["subject_001", "subject_004"])
def test_legs_cut_at_the_knees_are_refused(samples, stem):
    points, _, truth = samples[stem]
    knee = np.mean([truth["truth"]["markers"][f"{side}_knee"][2] for side in ("left", "right")])
    with pytest.raises(NotAHumanScanError, match=r"feet on the floor.*legs cut off\?"):
        prepare_scan(points[points[:, 2] > knee], rng=0)


@pytest.mark.parametrize("stem", ["subject_002", "subject_005"])
def test_head_cut_at_the_neck_is_refused(samples, stem):
    points, _, truth = samples[stem]
    landmarks = truth["landmarks"]
    shoulders = np.mean([landmarks[f"{side}. Acromion"][2] for side in ("Lt", "Rt")])
    neck = shoulders + 0.4 * (landmarks["Lt. Tragion"][2] - shoulders)
    with pytest.raises(NotAHumanScanError, match=r"head above the shoulders.*head cut off\?"):
        prepare_scan(points[points[:, 2] < neck], rng=0)


def test_cut_scan_is_refused_on_prepared_points_too(samples):
    points, _, truth = samples["subject_000"]
    knee = truth["truth"]["markers"]["left_knee"][2]
    check_whole_person(points)  # the whole body, already in the CAESAR frame
    with pytest.raises(NotAHumanScanError, match="legs cut off"):
        check_whole_person(points[points[:, 2] > knee] - [0.0, 0.0, knee])


def _variants(sub, rng):
    """Scans of the same body a valid input may come as: (name, points, mm per unit)."""
    noisy = sub + rng.normal(0.0, 3.0, sub.shape)
    strays = rng.uniform(sub.min(axis=0) - 100.0, sub.max(axis=0) + 100.0, (len(sub) // 100, 3))
    # a detached hand-sized blob beside the hand, at hip height
    hip = [sub[:, 0].max() + 120.0, 0.0, sub[:, 2].min() + 0.5 * np.ptp(sub[:, 2])]
    blob = hip + rng.normal(0.0, 25.0, (300, 3))
    return [
        ("subsampled", sub, 1.0),
        ("yawed", sub @ rotation_z(130.0).T, 1.0),
        ("lying", sub @ rotation_x(90.0).T, 1.0),
        ("upside_down", sub @ rotation_x(180.0).T, 1.0),
        ("metres", sub * 1e-3, 1e3),
        ("noise_outliers", np.concatenate([noisy, strays]), 1.0),
        ("detached_blob", np.concatenate([sub, blob]), 1.0),
    ]


@pytest.mark.parametrize("stem", STEMS)
def test_valid_variants_are_accepted(samples, stem):
    # subject_002 stands on a platform in view, subject_004 lacks a hand
    _, sub, truth = samples[stem]
    for name, points, scale in _variants(sub, np.random.default_rng(1)):
        prepared = prepare_scan(points, rng=0)
        # the scanner sees little of the top of the head: up to ~15 mm short
        assert -25.0 < prepared.stature - truth["stature"] < 15.0, name
        assert prepared.frame.scale == scale, name


@pytest.mark.parametrize("stem", ["subject_000", "subject_005"])
def test_person_on_a_large_floor_is_prepared(samples, stem):
    points, _, _ = samples[stem]
    body = points[:: len(points) // 40_000]
    floor = room_floor(0.0, np.random.default_rng(3))
    alone = prepare_scan(body, rng=0)
    prepared = prepare_scan(np.concatenate([body, floor]), rng=0)
    assert prepared.stature == pytest.approx(alone.stature, abs=15.0)
    np.testing.assert_allclose(prepared.frame.up, [0.0, 0.0, 1.0], atol=1e-9)
    # the floor went, the body stayed
    assert prepared.removed["floor"] + prepared.removed["platform"] > 0.98 * len(floor)
    assert len(prepared.points) > 0.99 * len(alone.points)
    # in metres too (units read from the body, not the room)
    in_metres = prepare_scan(np.concatenate([body, floor]) * 1e-3, rng=0)
    assert in_metres.units == "m"
    assert in_metres.stature == pytest.approx(prepared.stature, abs=1.0)


def test_a_flat_front_view_is_not_taken_for_a_floor(samples):
    # a single view of a flat body's front (a sample's, its depth squashed to
    # 30 %): a fifth of its points within a few mm of one plane, as a floor's
    # would be, but the body lies along that plane instead of rising from it
    # (a synthetic flash view lost its feet and the top of its head to this)
    from geomark.preprocess import crop_large_floor

    points, _, _ = samples["subject_000"]
    body = points[:: len(points) // 40_000]
    front = body[body[:, 1] < np.median(body[:, 1])].copy()
    front[:, 1] = (front[:, 1] - front[:, 1].min()) * 0.3
    kept, removed = crop_large_floor(front)
    assert removed == 0 and len(kept) == len(front)


@pytest.mark.parametrize("tilt", [4.0, 15.0])
def test_person_on_a_tilted_floor_is_prepared(samples, tilt):
    points, _, _ = samples["subject_001"]
    body = points[:: len(points) // 40_000]
    scene = np.concatenate([body, room_floor(0.0, np.random.default_rng(4))])
    rot = rotation_x(tilt) @ rotation_z(20.0)
    alone = prepare_scan(body @ rot.T, rng=0)
    prepared = prepare_scan(scene @ rot.T, rng=0)
    assert prepared.stature == pytest.approx(alone.stature, abs=15.0)
    if tilt > 10.0:  # beyond snapping to the input axes: up is the floor's normal
        angle = np.degrees(np.arccos(prepared.frame.up @ rot[:, 2]))
        assert angle < 1.0


def test_units_message_names_the_units_that_would_fit(samples):
    _, sub, _ = samples["subject_000"]
    with pytest.raises(NotAHumanScanError, match=r"inches\?"):
        detect_units(sub / 25.4)
    with pytest.raises(NotAHumanScanError, match=r"kilometres\?"):
        detect_units(sub * 1e-6)
