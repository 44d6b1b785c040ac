"""Per-marker uncertainty radii: the MarkerSet field, the table, the evidence, the coverage."""

import json

import numpy as np
import pytest
from scipy.stats import chi2

from geomark.errors import InputError
from geomark.markers import MARKER_NAMES, MarkerSet
from geomark.uncertainty import (
    LEVELS,
    coverage,
    fit_table,
    load_table,
    marker_evidence,
    marker_radii,
    with_uncertainty,
)

IDENTITY = {"rotation": np.eye(3).tolist(), "origin": [0.0, 0.0, 0.0], "scale_to_mm": 1.0}
AT68 = LEVELS.index(0.68)


def _table(groups, *, scale="stature", method="demo", terms=None):
    """A table whose every marker has ``groups`` {key: radius at every level}; its entry
    names the evidence ``terms`` it was fitted with when given (else: every term)."""
    entry = {key: {"count": 50, "radius": [r] * len(LEVELS)} for key, r in groups.items()}
    markers = {name: entry for name in MARKER_NAMES}
    method_entry = {"scale": scale, "markers": markers}
    if terms is not None:
        method_entry["terms"] = list(terms)
    return {"levels": list(LEVELS), "methods": {method: method_entry}}


def _estimate(units="mm", stature=1800.0, **kwargs):
    kwargs = {"method": "demo"} | kwargs
    frame = IDENTITY | {"stature": stature} | kwargs.pop("frame", {})
    return MarkerSet.from_array(np.zeros((13, 3)), units=units, frame=frame, **kwargs)


def test_marker_json_round_trip_keeps_the_uncertainty_and_reads_json_without_it():
    ms = _estimate(uncertainty={"head": 12.5, "left_knee": 0})
    data = json.loads(ms.to_json())
    assert data["uncertainty"] == {"head": 12.5, "left_knee": 0.0}
    back = MarkerSet.from_json(ms.to_json())
    assert back.uncertainty == {"head": 12.5, "left_knee": 0.0}
    # marker JSON written before the field existed, or with null, has none
    del data["uncertainty"]
    assert MarkerSet.from_dict(data).uncertainty == {}
    assert "uncertainty" not in MarkerSet.from_dict(data).to_dict()
    assert MarkerSet.from_dict(data | {"uncertainty": None}).uncertainty == {}


@pytest.mark.parametrize(
    "uncertainty, message",
    [
        ([1.0], "expected uncertainty as a mapping of marker name to a radius"),
        ({"nose": 1.0}, "expected uncertainty of marker names"),
        ({"head": -1.0}, "uncertainty of 'head' as a finite radius >= 0, got -1.0"),
        ({"head": float("nan")}, "uncertainty of 'head' as a finite radius >= 0, got nan"),
        ({"head": float("inf")}, "uncertainty of 'head' as a finite radius >= 0"),
        ({"head": True}, "uncertainty of 'head' as a finite radius >= 0, got True"),
        ({"head": "5"}, "uncertainty of 'head' as a finite radius >= 0, got '5'"),
    ],
)
def test_bad_uncertainty_is_a_one_line_input_error(uncertainty, message):
    with pytest.raises(InputError, match=message) as caught:
        MarkerSet.from_array(np.zeros((13, 3)), uncertainty=uncertainty)
    assert "\n" not in str(caught.value)
    data = MarkerSet.from_array(np.zeros((13, 3))).to_dict() | {"uncertainty": uncertainty}
    with pytest.raises(InputError, match=message):
        MarkerSet.from_dict(data)


def test_radii_are_shares_of_stature_in_the_markers_units():
    table = _table({"all": 0.02})
    in_mm = with_uncertainty(_estimate(), table=table)
    in_m = with_uncertainty(_estimate(units="m", stature=1.8), table=table)
    assert in_mm.uncertainty == pytest.approx({name: 36.0 for name in MARKER_NAMES})
    assert in_m.uncertainty == pytest.approx({name: 0.036 for name in MARKER_NAMES})
    # a taller body gets a larger radius
    assert with_uncertainty(_estimate(stature=1500.0), table=table).uncertainty["head"] == (
        pytest.approx(30.0)
    )
    # a table fitted in mm gives mm radii converted to the markers' units
    in_m = with_uncertainty(
        _estimate(units="m", stature=1.8), table=_table({"all": 40.0}, scale="mm")
    )
    assert in_m.uncertainty["head"] == pytest.approx(0.04)


def test_with_uncertainty_reads_a_given_table_and_file(tmp_path):
    path = tmp_path / "table.json"
    path.write_text(json.dumps(_table({"all": 0.01})))
    assert with_uncertainty(_estimate(), table=path).uncertainty["head"] == pytest.approx(18.0)
    assert with_uncertainty(_estimate(), table=str(path)).uncertainty["head"] == pytest.approx(18.0)
    # the copy has the radii; the markers given are left as they were
    ms = _estimate()
    assert with_uncertainty(ms, table=path).uncertainty and ms.uncertainty == {}
    with pytest.raises(InputError, match="expected an uncertainty table"):
        with_uncertainty(ms, table=tmp_path / "missing.json")
    with pytest.raises(InputError, match="with levels and methods"):
        with_uncertainty(ms, table={"methods": {}})
    with pytest.raises(InputError, match="entry of 'demo' with markers and a scale"):
        with_uncertainty(ms, table={"levels": [0.68], "methods": {"demo": {"scale": "cm"}}})
    with pytest.raises(InputError, match="expected level one of"):
        marker_radii(ms, table=path, level=0.5001)


def test_flagged_markers_get_the_flagged_radius():
    table = _table({"all": 0.03, "unflagged": 0.01, "flagged": 0.1})
    ms = _estimate(flags={"left_knee": ["inferred"], "head": ["implausible:height"]})
    radii = with_uncertainty(ms, table=table).uncertainty
    assert radii["left_knee"] == pytest.approx(180.0) and radii["head"] == pytest.approx(180.0)
    assert radii["right_knee"] == pytest.approx(18.0)
    # without the flags term every marker takes its joint's overall radius
    assert marker_radii(ms, table=table, terms=())["left_knee"] == pytest.approx(54.0)


def test_a_method_without_calibration_a_missing_marker_or_stature_get_no_radius():
    table = _table({"all": 0.01})
    assert with_uncertainty(_estimate(method="skeleton"), table=table).uncertainty == {}
    assert with_uncertainty(_estimate(), method="maier2011", table=table).uncertainty == {}
    assert with_uncertainty(_estimate(frame={"stature": None}), table=table).uncertainty == {}
    array = np.zeros((13, 3))
    array[MARKER_NAMES.index("left_wrist")] = np.nan
    ms = MarkerSet.from_array(array, method="demo", frame={"stature": 1800.0})
    radii = with_uncertainty(ms, table=table).uncertainty
    assert "left_wrist" not in radii and len(radii) == 12


def test_shipped_table_calibrates_both_methods_and_not_others():
    table = load_table()
    assert {"skeleton", "maier2011"} <= set(table["methods"])
    head = table["methods"]["skeleton"]["markers"]["head"]["all"]["radius"]
    assert head == sorted(head) and 0 < head[AT68] < 0.2  # shares of stature, rising with q
    assert with_uncertainty(_estimate(method="not-a-method")).uncertainty == {}


def _gaussian_samples(rng, n, sigma, stature, flagged=0):
    """Estimates whose errors are isotropic Gaussian of per-axis ``sigma`` (mm) about zero
    truth; the left knee of the first ``flagged`` of them is flagged."""
    truth = MarkerSet.from_array(np.zeros((13, 3)))
    out = []
    for i in range(n):
        flags = {"left_knee": ["inferred"]} if i < flagged else {}
        est = MarkerSet.from_array(
            rng.normal(0.0, sigma, (13, 3)), frame={"stature": stature}, flags=flags
        )
        out.append((est, truth, marker_evidence(est)))
    return out


def test_fitted_radius_and_coverage_of_gaussian_errors_have_the_known_answer():
    rng = np.random.default_rng(7)
    sigma, stature = 10.0, 2000.0
    table = fit_table({"demo": _gaussian_samples(rng, 400, sigma, stature)})
    true_r68 = sigma * np.sqrt(chi2.ppf(0.68, 3))  # 18.7 mm
    # left and right pooled: 800 errors per joint pin the 68 % quantile within a few %
    fitted = table["methods"]["demo"]["markers"]["left_knee"]["all"]["radius"][AT68]
    assert fitted * stature == pytest.approx(true_r68, rel=0.05)
    fresh = _gaussian_samples(rng, 200, sigma, stature)
    errors = np.array([np.linalg.norm(est.to_array(), axis=1) for est, _, _ in fresh])
    radii = [
        [with_uncertainty(est, method="demo", table=table).uncertainty[n] for n in MARKER_NAMES]
        for est, _, _ in fresh
    ]
    assert coverage(errors, radii) == pytest.approx(0.68, abs=0.03)
    factors = np.array([0.5, 1.0, 2.0])
    expected = chi2.cdf(factors**2 * chi2.ppf(0.68, 3), 3)  # 0.17, 0.68, 0.9995
    np.testing.assert_allclose(coverage(errors, true_r68, factors), expected, atol=0.03)


def test_a_group_with_too_few_markers_falls_back_to_the_coarser_one():
    samples = _gaussian_samples(np.random.default_rng(3), 30, 10.0, 1800.0, flagged=4)
    table = fit_table({"demo": samples}, min_count=10)
    knee = table["methods"]["demo"]["markers"]["left_knee"]
    # 60 knees (both sides pooled), 4 flagged: too few for a flagged group
    assert knee["all"]["count"] == 60 and knee["unflagged"]["count"] == 56
    assert "flagged" not in knee and knee == table["methods"]["demo"]["markers"]["right_knee"]
    flagged = with_uncertainty(samples[0][0], table=table, method="demo").uncertainty
    assert flagged["left_knee"] == pytest.approx(knee["all"]["radius"][AT68] * 1800.0)
    assert flagged["right_knee"] == pytest.approx(knee["unflagged"]["radius"][AT68] * 1800.0)
    # fewer markers than min_count in all: no radius at all
    few = fit_table({"demo": samples[:4]}, min_count=10)
    assert few["methods"]["demo"]["markers"]["left_knee"] == {}
    assert with_uncertainty(samples[0][0], table=few, method="demo").uncertainty == {}


def _ring(centre, radius, angles, heights):
    a, z = np.meshgrid(angles, heights)
    return np.column_stack(
        [centre[0] + radius * np.cos(a.ravel()), centre[1] + radius * np.sin(a.ravel()), z.ravel()]
    )


def test_enclosure_tells_a_marker_seen_all_round_from_one_seen_from_the_front():
    ms = _estimate(units="m", stature=1.8, flags={"head": ["inferred"]})
    heights = np.linspace(-0.01, 0.01, 5)
    # a limb 50 mm in radius around the markers at the origin, in metres: all round
    whole = _ring((0.0, 0.0), 0.05, np.linspace(-np.pi, np.pi, 90, endpoint=False), heights)
    # the same limb seen by one camera in front (-y is the subject's front)
    front = whole[whole[:, 1] < 0]
    seen = marker_evidence(ms, whole)
    assert {seen[name]["enclosure"] for name in MARKER_NAMES} == {"enclosed"}
    assert seen["head"]["flags"] == "flagged" and seen["left_knee"]["flags"] == "unflagged"
    one_side = marker_evidence(ms, front)
    assert {one_side[name]["enclosure"] for name in MARKER_NAMES} == {"open"}
    # an entry fitted with these two terms (before the view term) keeps its groups
    table = _table(
        {"all": 0.05, "unflagged/enclosed": 0.01, "unflagged/open": 0.04},
        terms=("flags", "enclosure"),
    )
    assert with_uncertainty(ms, table=table, points=whole).uncertainty["left_knee"] == (
        pytest.approx(0.018)
    )
    assert with_uncertainty(ms, table=table, points=front).uncertainty["left_knee"] == (
        pytest.approx(0.072)
    )
    # no unflagged group: the head (flagged) falls back to the joint's radius
    assert with_uncertainty(ms, table=table, points=front).uncertainty["head"] == (
        pytest.approx(0.09)
    )


def _trunk(stature, *, back=True):
    """Points of an elliptic trunk (300 x 220 mm) over the height the view is read in;
    only its front half (-y) when not ``back``."""
    angles = np.linspace(-np.pi, np.pi, 120, endpoint=False)
    points = _ring((0.0, 0.0), 1.0, angles, np.linspace(0.55, 0.75, 40) * stature)
    points *= [150.0, 110.0, 1.0]
    return points if back else points[points[:, 1] < 0]


def test_view_tells_a_trunk_seen_all_round_from_one_seen_by_a_single_camera():
    ms = _estimate(stature=1800.0)
    round_, single = _trunk(1800.0), _trunk(1800.0, back=False)
    assert {e["view"] for e in marker_evidence(ms, round_).values()} == {"all-round"}
    assert {e["view"] for e in marker_evidence(ms, single).values()} == {"single-view"}
    table = _table(
        {"all": 0.05, "unflagged": 0.03, "unflagged/all-round": 0.01, "unflagged/single-view": 0.02}
    )
    assert with_uncertainty(ms, table=table, points=round_).uncertainty["head"] == (
        pytest.approx(18.0)
    )
    assert with_uncertainty(ms, table=table, points=single).uncertainty["head"] == (
        pytest.approx(36.0)
    )
    # without points the view is not known: the flags' group alone
    assert with_uncertainty(ms, table=table).uncertainty["head"] == pytest.approx(54.0)


def test_fitted_groups_join_the_evidence_in_the_order_of_the_entrys_terms():
    samples = _gaussian_samples(np.random.default_rng(5), 12, 10.0, 1800.0)
    for i, (_, _, evidence) in enumerate(samples):
        for name in MARKER_NAMES:
            evidence[name] |= {"view": "single-view" if i % 2 else "all-round", "enclosure": "open"}
    entry = fit_table({"demo": samples})["methods"]["demo"]
    assert entry["terms"] == ["flags", "view", "enclosure"]
    knee = entry["markers"]["left_knee"]
    assert knee["unflagged/single-view/open"]["count"] == 12  # 6 scans, both knees
    assert knee["unflagged/all-round"]["count"] == knee["unflagged/open"]["count"] / 2 == 12


def test_enclosure_needs_the_markers_frame():
    ms = MarkerSet.from_array(np.zeros((13, 3)), frame={"stature": 1800.0})
    with pytest.raises(InputError, match="frame has rotation, origin and scale_to_mm"):
        marker_evidence(ms, np.zeros((10, 3)))
    with pytest.raises(InputError, match="scan points as an"):
        marker_evidence(_estimate(), np.zeros(10))


def test_an_estimate_gets_a_radius_for_every_marker_from_the_shipped_table():
    import geomark as gm

    scan = gm.read_scan("data_samples/subject_001.ply")
    ms, stages = gm.estimate_markers(scan, method="skeleton", rng=0, return_stages=True)
    with_points = with_uncertainty(ms, points=scan).uncertainty
    flags_only = with_uncertainty(ms).uncertainty
    assert set(with_points) == set(flags_only) == set(MARKER_NAMES)
    # the prepared scan stands for its body points, taken back to the scan's frame
    prepared = stages.prepared
    assert with_uncertainty(ms, points=prepared).uncertainty == (
        with_uncertainty(ms, points=prepared.frame.to_input(prepared.points)).uncertainty
    )
    # mm radii of a body's joints: more than a millimetre, less than a limb
    assert all(1.0 < r < 500.0 for r in [*with_points.values(), *flags_only.values()])
    assert with_points != flags_only  # the points sharpen at least one marker's radius


SKELETON = {
    "head": (0.0, 0.0, 1650.0),
    "shoulder": (180.0, 0.0, 1450.0),
    "elbow": (200.0, 0.0, 1200.0),
    "wrist": (200.0, 0.0, 960.0),
    "hip": (90.0, 0.0, 950.0),
    "knee": (95.0, 0.0, 500.0),
    "ankle": (100.0, 0.0, 80.0),
}


def _posed(bends):
    """(13, 3) markers of a standing skeleton (mm, CAESAR frame) whose forearms are bent
    forwards by ``bends`` (left, right) degrees at the elbow."""
    out = []
    for name in MARKER_NAMES:
        side, _, joint = name.rpartition("_")
        x, y, z = SKELETON[joint]
        mirror = -1.0 if side == "right" else 1.0
        if joint == "wrist":
            a = np.radians(bends[0 if side == "left" else 1])
            ex, _, ez = SKELETON["elbow"]
            x, y, z = ex, -240.0 * np.sin(a), ez - 240.0 * np.cos(a)
        out.append((mirror * x, y, z))
    return np.array(out)


ARM_JOINTS = ("shoulder", "elbow", "wrist")


def _bent_arm_samples(rng, n, bend_sd):
    """Estimates whose arm markers' errors grow with the elbow's bend (per-axis sd
    4 mm x (1 + bend / 20 degrees)), the others' not (4 mm)."""
    out = []
    arm = np.array([n.rpartition("_")[2] in ARM_JOINTS for n in MARKER_NAMES])
    for _ in range(n):
        bends = np.abs(rng.normal(0.0, bend_sd, 2))
        truth = _posed(bends)
        sd = np.full(13, 4.0)
        for k, side in enumerate(("left", "right")):
            rows = [i for i, m in enumerate(MARKER_NAMES) if m.startswith(side) and arm[i]]
            sd[rows] = 4.0 * (1.0 + bends[k] / 20.0)
        estimate = truth + rng.normal(0.0, 1.0, (13, 3)) * sd[:, None]
        est = MarkerSet.from_array(estimate, method="demo", frame=IDENTITY | {"stature": 1800.0})
        out.append((est, MarkerSet.from_array(truth), marker_evidence(est)))
    return out


def test_chain_vectors_are_shares_of_stature_in_the_caesar_frame_mirrored_on_the_right():
    from geomark.uncertainty import chain_vectors

    ms = MarkerSet.from_array(_posed((0.0, 30.0)), frame=IDENTITY | {"stature": 1800.0})
    vectors = chain_vectors(ms)
    left = vectors["arm", ("left_shoulder", "left_elbow", "left_wrist")]
    right = vectors["arm", ("right_shoulder", "right_elbow", "right_wrist")]
    np.testing.assert_allclose(left, np.r_[20.0, 0.0, -250.0, 0.0, 0.0, -240.0] / 1800.0)
    a = np.radians(30.0)
    np.testing.assert_allclose(
        right, np.r_[20.0, 0.0, -250.0, 0.0, -240.0 * np.sin(a), -240.0 * np.cos(a)] / 1800.0
    )
    # the same body in metres, in a frame turned about the vertical, reads the same
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    frame = {"rotation": turn.tolist(), "origin": [0.0, 0.0, 0.0], "scale_to_mm": 1000.0}
    in_m = MarkerSet.from_array(
        _posed((0.0, 30.0)) @ turn / 1000.0, units="m", frame=frame | {"stature": 1.8}
    )
    for key, vector in chain_vectors(in_m).items():
        np.testing.assert_allclose(vector, vectors[key], atol=1e-12)


def test_radii_widen_with_an_unusual_pose_and_stay_calibrated_beyond_the_tuning_poses():
    from geomark.uncertainty import atypicality

    rng = np.random.default_rng(21)
    tune = _bent_arm_samples(rng, 300, bend_sd=15.0)
    wider = _bent_arm_samples(rng, 300, bend_sd=40.0)  # arms bent further than in tune
    widened = fit_table({"demo": tune})
    plain = fit_table({"demo": tune}, widen=False)
    model = widened["methods"]["demo"]["atypicality"]
    assert "atypicality" not in plain["methods"]["demo"]
    # the arm's errors grow with the pose's distance from tune's
    assert model["slopes"]["elbow"] > 0.5 and model["slopes"]["wrist"] > 0.5
    frame = IDENTITY | {"stature": 1800.0}
    straight = MarkerSet.from_array(_posed((0.0, 0.0)), method="demo", frame=frame)
    bent = MarkerSet.from_array(_posed((0.0, 70.0)), method="demo", frame=frame)
    i = MARKER_NAMES.index("right_wrist")
    assert atypicality(bent, model["chains"])[i] > 3 * atypicality(straight, model["chains"])[i]
    assert (
        marker_radii(bent, table=widened)["right_wrist"]
        > 2 * (marker_radii(straight, table=widened)["right_wrist"])
    )
    arm = [i for i, n in enumerate(MARKER_NAMES) if n.rpartition("_")[2] in ARM_JOINTS]

    def covered(samples, table, columns=slice(None)):
        errors = [np.linalg.norm(e.to_array() - t.to_array(), axis=1) for e, t, _ in samples]
        radii = [[marker_radii(e, table=table)[n] for n in MARKER_NAMES] for e, _, _ in samples]
        return coverage(np.array(errors)[:, columns], np.array(radii)[:, columns])

    # on fresh subjects of tune's poses the widened radii are calibrated ...
    same = _bent_arm_samples(rng, 300, bend_sd=15.0)
    assert covered(same, widened) == pytest.approx(0.68, abs=0.04)
    # ... and on arms bent further they stay near it (0.74 measured), where
    # the plain radii fall far short (0.40)
    assert covered(wider, widened, arm) == pytest.approx(0.68, abs=0.08)
    assert covered(wider, plain, arm) < 0.5
    assert covered(wider, widened) == pytest.approx(0.68, abs=0.06)


def test_a_frame_that_cannot_reach_the_caesar_frame_keeps_the_groups_radius():
    rng = np.random.default_rng(4)
    table = fit_table({"demo": _bent_arm_samples(rng, 60, bend_sd=15.0)})
    assert "atypicality" in table["methods"]["demo"]
    bent = _posed((0.0, 70.0))
    placed = MarkerSet.from_array(bent, method="demo", frame=IDENTITY | {"stature": 1800.0})
    bare = MarkerSet.from_array(bent, method="demo", frame={"stature": 1800.0})
    group = table["methods"]["demo"]["markers"]["right_wrist"]["unflagged"]["radius"][AT68]
    # without rotation, origin and scale the pose cannot be read: no widening
    assert marker_radii(bare, table=table)["right_wrist"] == pytest.approx(group * 1800.0)
    assert marker_radii(placed, table=table)["right_wrist"] > 1.5 * group * 1800.0
    # a chain with a marker missing is not widened either
    missing = bent.copy()
    missing[MARKER_NAMES.index("right_elbow")] = np.nan
    gap = MarkerSet.from_array(missing, method="demo", frame=IDENTITY | {"stature": 1800.0})
    radii = marker_radii(gap, table=table)
    assert "right_elbow" not in radii
    assert radii["right_wrist"] == pytest.approx(group * 1800.0)
