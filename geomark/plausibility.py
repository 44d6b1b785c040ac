"""Anatomical plausibility of 13 estimated markers: flags so gross errors are never silent.

Each rule is a small function that checks one thing every standing adult
satisfies, whatever the body, and returns the markers that fail it; a failing
marker gets the flag ``"implausible:<rule>"``. Marker-only rules:

``height``
    Head, shoulders, hips, knees and ankles at heights (as shares of stature)
    real adults span.
``segment_length``
    Upper arm, forearm, thigh, shank, shoulder and hip breadth within the
    lengths real adults span; the shoulder-wrist distance no longer than the
    longest arms.
``segment_ratio``
    The left and right segment of a pair equally long; thigh to shank within
    the real range.
``symmetry``
    Left and right hips, knees, ankles at one height; hips and shoulders as
    far from the body's midline on both sides; the head on the midline.
``side``
    Every left marker left of the midline, every right one right of it.

The midline is that of the part a marker is on: the head and arms, or the
legs (a lean or a tilted head moves the one over the other); each is the
median of its left/right midpoints, so one misplaced marker does not move it.
``shoulder_level``
    The two shoulders at one height.
``same_leg``
    The knees (ankles) apart: two knees closer than a knee's width are on
    one leg.
``forearm_backwards``
    Each wrist no further behind its elbow than :data:`FOREARM_BACK` of
    stature: an elbow extends only a few degrees past straight, and standing
    people bend it forwards (on the synthetic populations the true wrist is
    never more than 3 mm behind the elbow).
``thigh_upright``
    Each hip joint centre over its knee's, seen from the side, within
    :data:`THIGH_LEAN` of stature: a standing thigh is within about 19
    degrees of vertical (on the synthetic populations the true hip lies
    0.010-0.046 of stature in front of the knee).

Rules that read the body's surface (``points`` given):

``hip_outside_pelvis``
    A hip inside the torso's section at its height, clear of its edges
    (``side`` keeps it off the midline).
``below_crotch``
    A hip joint centre above the crotch (the top of the gap between the legs).
``above_shoulder_top``, ``below_shoulder_top``
    A shoulder joint centre below the top of the shoulder beside it, by about
    the acromion's height above the joint.
``same_leg``
    Instead: each knee (ankle) nearer the middle of its own leg than of the
    other in the horizontal slice through them (two sections, or the two
    halves of one when the legs touch).
``outside_body``
    Each limb joint inside one of the body's sections in the horizontal
    slice through it (of the points at the joint's depth): not in the gap
    between the legs or between an arm and the torso.

With points, the legs' midline is the middle of the two legs at knee height.

Where a segment is out of range, the marker blamed follows the chain:
shoulder → elbow → wrist and hip → knee → ankle; a bad first segment with a
good second one blames the proximal end (shoulder, hip), a bad second with a
good first the distal end (wrist, ankle), both bad the joint between them.

Ranges come from ANSUR II (:func:`ansur_ranges`, stored once in
:data:`ANSUR_RANGES`): the 0.1st and 99.9th percentiles over all 6,068
adults of each landmark measure divided by stature, turned into joint-centre
terms by the known differences between the joint centres and the ANSUR
landmarks (:data:`JOINT_OFFSETS`), and widened by :data:`SLACK` for the error
a good estimate still has.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .markers import MARKER_NAMES, _height_bands

#: ANSUR II measures (expressions of its columns, mm) behind each range.
ANSUR_MEASURES = {
    "head_height": ("stature", "-", "tragiontopofhead"),
    "shoulder_height": ("acromialheight",),
    "hip_height": ("trochanterionheight",),
    "knee_height": ("lateralfemoralepicondyleheight",),
    "ankle_height": ("lateralmalleolusheight",),
    "upper_arm": ("acromionradialelength",),
    "lower_arm": ("radialestylionlength",),
    "thigh": ("trochanterionheight", "-", "lateralfemoralepicondyleheight"),
    "shank": ("lateralfemoralepicondyleheight", "-", "lateralmalleolusheight"),
    "shoulder_breadth": ("biacromialbreadth",),
    "hip_breadth": ("bicristalbreadth",),
}

#: How a joint-centre measure relates to its ANSUR landmark measure L:
#: ``scale * L + offset`` with the offset anywhere in ``(low, high)`` mm.
#: Shoulder: the joint centre lies 0.17 of the acromion–elbow distance below
#: the acromion (Rab et al. 2002), so heights drop by 40–80 mm and the upper
#: arm shortens by that 0.17 and by the 0–50 mm the epicondyles' midpoint
#: lies above radiale (which lengthens the forearm as much; the wrist centre
#: is within 20 mm of the stylion). Hip: the joint centre is level with the
#: trochanter within ~40 mm and 0.72 of the ASIS breadth apart (thesis eq.
#: 16), the ASIS breadth 0.88 of the bicristal one. Knee and ankle: the
#: epicondyles' (malleoli's) midpoint, the medial one 10–25 mm higher.
#: Shoulder heights: the joint 40–80 mm below the acromion, and a shrug or a
#: lean (+40 / −20 mm); the head (midpoint of the tragions) a tilt.
JOINT_OFFSETS = {
    "head_height": (1.0, (-40.0, 30.0)),
    "shoulder_height": (1.0, (-100.0, 0.0)),
    "hip_height": (1.0, (-50.0, 50.0)),
    "knee_height": (1.0, (-20.0, 30.0)),
    "ankle_height": (1.0, (-10.0, 30.0)),
    "upper_arm": (0.83, (-60.0, 0.0)),
    "lower_arm": (1.0, (0.0, 70.0)),
    "arm_length": (1.0, (-40.0, 40.0)),
    "thigh": (1.0, (-50.0, 50.0)),
    "shank": (1.0, (-25.0, 35.0)),
    "shoulder_breadth": (1.0, (-60.0, 40.0)),
    "hip_breadth": (0.634, (-40.0, 40.0)),
}

#: Percentiles of ANSUR II that bound each range.
PERCENTILES = (0.1, 99.9)

#: ``(low, median, high)`` of each ANSUR measure over stature, of the
#: thigh-to-shank ratio (``leg_ratio``, in joint-centre terms: the offsets of
#: :data:`JOINT_OFFSETS` applied against each other) and of the joint-centre
#: arm length (``arm_length``: upper arm and forearm as in
#: :data:`JOINT_OFFSETS`, whose elbow offsets cancel), at :data:`PERCENTILES`
#: over all 6,068 ANSUR II adults. Computed once by :func:`ansur_ranges`
#: (``python -c "import geomark.plausibility as p; print(p.ansur_ranges())"``);
#: tests/test_plausibility.py checks these against the shipped tables.
ANSUR_RANGES = {
    "head_height": (0.9091, 0.9244, 0.9373),
    "shoulder_height": (0.7907, 0.8202, 0.8463),
    "hip_height": (0.4700, 0.5143, 0.5668),
    "knee_height": (0.2551, 0.2815, 0.3143),
    "ankle_height": (0.0311, 0.0406, 0.0504),
    "upper_arm": (0.1722, 0.1908, 0.2106),
    "lower_arm": (0.1309, 0.1509, 0.1731),
    "thigh": (0.1977, 0.2326, 0.2715),
    "shank": (0.2145, 0.2407, 0.2753),
    "shoulder_breadth": (0.1935, 0.2330, 0.2659),
    "hip_breadth": (0.1311, 0.1594, 0.2098),
    "leg_ratio": (0.6268, 0.9658, 1.385),
    "arm_length": (0.2824, 0.3092, 0.3413),
}

#: Estimation error a good marker may still have, mm: ranges are widened by
#: it (tuned on the benchmarks/bench_flags.py tuning population).
SLACK = 10.0

#: Thresholds as shares of stature (tuned on the bench_flags.py tuning
#: population; see each rule).
LEVEL_TOLERANCE = 0.02  # left/right height difference of hips, knees, ankles
SHOULDER_LEVEL_TOLERANCE = 0.03  # of the shoulders (shrug, lean)
LENGTH_TOLERANCE = 0.025  # left/right difference of a segment's length
LATERAL_TOLERANCE = 0.02  # left/right difference of distances from the midline
HEAD_TOLERANCE = 0.035  # head off the midline (tilt, lean)
#: Least distance from the midline, share of stature, per joint.
SIDE_MARGIN = {"shoulder": 0.05, "elbow": 0.05, "wrist": 0.04, "hip": 0.025, "knee": 0.01,
               "ankle": 0.01}  # fmt: skip
#: Least distance between the two knees (ankles): a knee's width is ~0.055 of
#: stature, so two joint centres closer than this are on one leg.
SAME_LEG_GAP = 0.035
#: How far behind its elbow (of stature, y) a wrist may be; the margin is the
#: error of a good estimate of the elbow's depth.
FOREARM_BACK = 0.006
#: How far in front of or behind its knee (of stature, y) a hip joint centre
#: may lie: 0.08 of stature against a thigh of ~0.245 is 19 degrees.
THIGH_LEAN = 0.08
#: A horizontal slice's points more than this apart (mm) start a new section.
SECTION_GAP = 15.0
#: How far (mm) outside a section's extent a joint may still be (skin noise,
#: a section's edge missing from the scan).
OUTSIDE_MARGIN = 5.0
#: Half-height of the horizontal slices read from the surface, mm.
SLICE_HALF = 10.0
#: Depth band (share of stature) either side of a marker whose points make
#: the sections it must lie in: a limb's depth, so the torso in front or
#: behind does not close a gap beside the limb.
DEPTH_BAND = 0.06
#: Height (share of stature) where the legs' middle is read, below the hands.
_KNEE_SLICE = 0.27
#: Reach either side of the legs' midline within which legs are looked for.
_LEG_REACH = 0.2
#: The markers whose left/right midpoints give each part's midline.
_PARTS = {"upper": ("head", "shoulder", "elbow", "wrist"), "legs": ("hip", "knee", "ankle")}
#: Least height of a hip joint centre above the crotch, share of stature:
#: 0.026-0.21 on the tuning population's truth (the occluded fold makes the
#: crotch look higher than it is, so the truth's least clearance is small).
CROTCH_CLEARANCE = 0.02
#: Step (mm) of the search down from the hips for the crotch.
_CROTCH_STEP = 4.0
#: Shoulder joint centre below the top of the shoulder beside it, share of
#: stature: at least / at most.
SHOULDER_DEPTH = (0.0, 0.075)


def plausibility_flags(markers, *, stature, points=None):
    """Flag the markers that no real adult's anatomy allows.

    Parameters
    ----------
    markers : (13, 3) float
        Markers in :data:`~geomark.markers.MARKER_NAMES` order, CAESAR frame
        (z up, x the subject's left, y the subject's back), mm, floor at z = 0.
        A ``nan`` marker is not judged, nor are the rules that need it.
    stature : float
        The subject's stature, mm.
    points : (n, 3) float, optional
        The body's points in the same frame (e.g. the prepared scan); the
        rules that read the surface run only with them.

    Returns
    -------
    dict of str to list of str
        Per marker name, its flags (``"implausible:<rule>"``), sorted; empty
        when plausible.

    Examples
    --------
    >>> import numpy as np
    >>> m = np.array([[0, 0, 1620], [200, 0, 1400], [-200, 0, 1400], [240, 0, 1110],
    ...               [-240, 0, 1110], [270, 0, 850], [-270, 0, 850], [85, 0, 900],
    ...               [-85, 0, 900], [100, 0, 490], [-100, 0, 490], [110, 0, 75],
    ...               [-110, 0, 75]], float)
    >>> sum(plausibility_flags(m, stature=1750.0).values(), [])
    []
    >>> m[1, 2] += 150  # the left shoulder 150 mm too high: so is the upper arm's length
    >>> plausibility_flags(m, stature=1750.0)["left_shoulder"]  # doctest: +NORMALIZE_WHITESPACE
    ['implausible:height', 'implausible:segment_length', 'implausible:segment_ratio',
     'implausible:shoulder_level']
    """
    markers = np.asarray(markers, dtype=np.float64)
    if markers.shape != (len(MARKER_NAMES), 3):
        raise InputError(
            f"expected a ({len(MARKER_NAMES)}, 3) marker array, got shape {markers.shape}"
        )
    if not np.isfinite(stature) or stature <= 0:
        raise InputError(f"expected a positive stature in mm, got {stature!r}")
    body = _Body(markers, float(stature), points)
    flags = {name: set() for name in MARKER_NAMES}
    rules = MARKER_RULES + (SURFACE_RULES if body.points is not None else ())
    for rule in rules:
        for name in rule(body):
            flags[name].add(f"implausible:{rule.__name__.lstrip('_')}")
    return {name: sorted(f) for name, f in flags.items()}


def to_caesar(marker_set):
    """(13, 3) float : a MarkerSet's markers in the CAESAR frame, mm.

    Undoes the input frame recorded by preprocessing (``marker_set.frame``:
    ``rotation``, ``origin``, ``scale_to_mm``), so markers returned in a
    scan's own frame and units can be judged by :func:`plausibility_flags`.
    """
    frame = marker_set.frame
    try:
        rotation = np.asarray(frame["rotation"], dtype=np.float64)
        origin = np.asarray(frame["origin"], dtype=np.float64)
        scale = float(frame["scale_to_mm"])
    except (KeyError, TypeError):
        raise InputError(
            f"expected a marker set whose frame has rotation, origin and scale_to_mm, "
            f"got frame keys {sorted(frame)}"
        ) from None
    return scale * (marker_set.to_array() - origin) @ rotation.T


def ansur_ranges(ansur=None, percentiles=PERCENTILES):
    """The ranges of :data:`ANSUR_RANGES`, computed from ANSUR II.

    Parameters
    ----------
    ansur : geomark.ansur.Ansur, optional
        Default: the shipped tables.
    percentiles : (2,) float

    Returns
    -------
    dict of str to (low, median, high)
    """
    from .ansur import load_ansur

    ansur = load_ansur() if ansur is None else ansur
    stature = ansur.columns["stature"]
    values = {name: _ansur_measure(ansur, spec) for name, spec in ANSUR_MEASURES.items()}
    out = {
        name: tuple(np.percentile(value / stature, [percentiles[0], 50.0, percentiles[1]]))
        for name, value in values.items()
    }

    def joint(name, end):
        scale, offsets = JOINT_OFFSETS[name]
        return scale * values[name] + offsets[end]

    ratio = values["thigh"] / values["shank"]
    out["leg_ratio"] = (
        np.percentile(joint("thigh", 0) / joint("shank", 1), percentiles[0]),
        np.median(ratio),
        np.percentile(joint("thigh", 1) / joint("shank", 0), percentiles[1]),
    )
    arm = (JOINT_OFFSETS["upper_arm"][0] * values["upper_arm"] + values["lower_arm"]) / stature
    out["arm_length"] = tuple(np.percentile(arm, [percentiles[0], 50.0, percentiles[1]]))
    return {name: tuple(round(float(v), 4) for v in row) for name, row in out.items()}


# --- the rules ---------------------------------------------------------------


def _height(body):
    """Head, shoulders, hips, knees, ankles at heights real adults span."""
    out = []
    for name in MARKER_NAMES:
        joint = name.rpartition("_")[2]
        if joint in ("elbow", "wrist") or not body.has(name):
            continue
        low, high = body.range(f"{joint}_height")
        if not low <= body[name][2] <= high:
            out.append(name)
    return out


def _segment_length(body):
    """Segments within the lengths real adults span (chain attribution)."""
    out = []
    for side in ("left", "right"):
        bad = {
            seg: not _within(body.length(side, seg), body.range(seg))
            for seg in ("upper_arm", "lower_arm", "thigh", "shank")
            if body.length(side, seg) is not None
        }
        # straight or bent, the shoulder-wrist distance is at most the arm's
        # length: when it is longer, the relatively longer segment is the bad one
        shoulder, wrist = f"{side}_shoulder", f"{side}_wrist"
        arm_ok = bad.get("upper_arm") is False and bad.get("lower_arm") is False
        if arm_ok and body.has(shoulder, wrist):
            reach = np.linalg.norm(body[shoulder] - body[wrist])
            if reach > body.range("arm_length")[1]:
                longer = max(
                    ("upper_arm", "lower_arm"),
                    key=lambda seg: body.length(side, seg) / body.typical(seg),
                )
                bad[longer] = True
        out += _blame(side, bad)
    for seg, joint in (("shoulder_breadth", "shoulder"), ("hip_breadth", "hip")):
        pair = (f"left_{joint}", f"right_{joint}")
        if body.has(*pair):
            breadth = np.linalg.norm(body[pair[0]] - body[pair[1]])
            if not _within(breadth, body.range(seg)):
                out += body.farther_from_typical_offset(joint)
    return out


def _segment_ratio(body):
    """Left and right segments equally long; thigh to shank in the real range."""
    bad = {"left": {}, "right": {}}
    for seg in ("upper_arm", "lower_arm", "thigh", "shank"):
        left, right = body.length("left", seg), body.length("right", seg)
        if left is None or right is None:
            continue
        if abs(left - right) > LENGTH_TOLERANCE * body.stature:
            typical = body.typical(seg)
            bad["left" if abs(left - typical) > abs(right - typical) else "right"][seg] = True
    low, _, high = ANSUR_RANGES["leg_ratio"]
    for side in ("left", "right"):
        thigh, shank = body.length(side, "thigh"), body.length(side, "shank")
        if thigh is None or shank is None or low <= thigh / shank <= high:
            continue
        worse = max(
            ("thigh", "shank"), key=lambda seg: abs(body.length(side, seg) / body.typical(seg) - 1)
        )
        bad[side][worse] = True
    return _blame("left", bad["left"]) + _blame("right", bad["right"])


def _symmetry(body):
    """Legs level left and right; hips and shoulders symmetric about the midline; head on it."""
    out = []
    for joint in ("hip", "knee", "ankle"):
        pair = (f"left_{joint}", f"right_{joint}")
        if body.has(*pair) and abs(body[pair[0]][2] - body[pair[1]][2]) > (
            LEVEL_TOLERANCE * body.stature
        ):
            typical = body.typical(f"{joint}_height")
            out.append(max(pair, key=lambda name: abs(body[name][2] - typical)))
    for joint in ("hip", "shoulder"):
        pair = (f"left_{joint}", f"right_{joint}")
        if body.has(*pair):
            offsets = [abs(body.lateral(name)) for name in pair]
            if abs(offsets[0] - offsets[1]) > LATERAL_TOLERANCE * body.stature:
                out += body.farther_from_typical_offset(joint, both=False)
    if body.has("head") and abs(body.lateral("head")) > HEAD_TOLERANCE * body.stature:
        out.append("head")
    return out


def _side(body):
    """Each left marker left of the midline, each right one right of it."""
    out = []
    for name in MARKER_NAMES[1:]:
        side, _, joint = name.partition("_")
        sign = 1.0 if side == "left" else -1.0
        if body.has(name) and sign * body.lateral(name) < SIDE_MARGIN[joint] * body.stature:
            out.append(name)
    return out


def _shoulder_level(body):
    """The two shoulders at one height."""
    pair = ("left_shoulder", "right_shoulder")
    if not body.has(*pair):
        return []
    if abs(body[pair[0]][2] - body[pair[1]][2]) <= SHOULDER_LEVEL_TOLERANCE * body.stature:
        return []
    if body.points is not None:
        expected = [body.shoulder_top(name) for name in pair]
        if None not in expected:
            depth = [top - body[name][2] for top, name in zip(expected, pair)]
            typical = np.mean(SHOULDER_DEPTH) * body.stature
            return [max(zip(pair, depth), key=lambda item: abs(item[1] - typical))[0]]
    typical = body.typical("shoulder_height")
    return [max(pair, key=lambda name: abs(body[name][2] - typical))]


def _same_leg(body):
    """Knees (ankles) further apart than a knee's width, and each in its own leg."""
    out = []
    for joint in ("knee", "ankle"):
        pair = (f"left_{joint}", f"right_{joint}")
        if not body.has(*pair):
            continue
        left, right = body[pair[0]], body[pair[1]]
        legs = None
        if body.points is not None:
            legs = body.leg_centres((left[2] + right[2]) / 2, around=body.midlines["legs"])
        if legs is not None:
            # each joint nearer its own leg's middle than the other leg's
            for name, own, other in ((pair[0], legs[1], legs[0]), (pair[1], legs[0], legs[1])):
                if abs(body[name][0] - own) > abs(body[name][0] - other):
                    out.append(name)
        elif left[0] - right[0] < SAME_LEG_GAP * body.stature:
            out += body.off_its_leg(joint)
    return out


def _outside_body(body):
    """Each limb joint inside a section of the body at its height and depth."""
    out = []
    for name in MARKER_NAMES[1:]:
        if not body.has(name):
            continue
        marker = body[name]
        sections = body.sections(marker[2], near_y=marker[1])
        if (
            len(sections)
            and not (
                (sections[:, 0] - OUTSIDE_MARGIN <= marker[0])
                & (marker[0] <= sections[:, 1] + OUTSIDE_MARGIN)
            ).any()
        ):
            out.append(name)
    return out


def _hip_outside_pelvis(body):
    """Each hip inside the torso's section at its height, clear of its edges."""
    out = []
    for name in ("left_hip", "right_hip"):
        if not body.has(name):
            continue
        section = body.section(body[name], containing=body.midline(name))
        if section is None:
            continue
        lo, hi = section
        margin = SIDE_MARGIN["hip"] * body.stature
        if not lo + margin / 2 <= body[name][0] <= hi - margin / 2:
            out.append(name)
    return out


def _below_crotch(body):
    """Each hip joint centre above the crotch (the top of the gap between the legs)."""
    crotch = body.crotch()
    if crotch is None:
        return []
    return [
        name
        for name in ("left_hip", "right_hip")
        if body.has(name) and body[name][2] - crotch < CROTCH_CLEARANCE * body.stature
    ]


def _above_shoulder_top(body):
    """Each shoulder joint centre below the top of the shoulder beside it."""
    return [name for name, depth in body.shoulder_depths() if depth < SHOULDER_DEPTH[0]]


def _below_shoulder_top(body):
    """... but not further below it than the acromion lies above the joint."""
    return [name for name, depth in body.shoulder_depths() if depth > SHOULDER_DEPTH[1]]


def _forearm_backwards(body):
    """Each wrist not behind its elbow: forearms point down or forwards."""
    return [
        f"{side}_wrist"
        for side in ("left", "right")
        if body.has(f"{side}_elbow", f"{side}_wrist")
        and body[f"{side}_wrist"][1] - body[f"{side}_elbow"][1] > FOREARM_BACK * body.stature
    ]


def _thigh_upright(body):
    """Each hip over its knee, seen from the side: standing thighs are near vertical."""
    return [
        f"{side}_hip"
        for side in ("left", "right")
        if body.has(f"{side}_hip", f"{side}_knee")
        and abs(body[f"{side}_hip"][1] - body[f"{side}_knee"][1]) > THIGH_LEAN * body.stature
    ]


MARKER_RULES = (_height, _segment_length, _segment_ratio, _symmetry, _side, _shoulder_level,
                _same_leg, _forearm_backwards, _thigh_upright)  # fmt: skip
SURFACE_RULES = (
    _hip_outside_pelvis,
    _below_crotch,
    _above_shoulder_top,
    _below_shoulder_top,
    _outside_body,
)


# --- helpers -----------------------------------------------------------------

#: The two ends of each limb segment, and the chains they form.
_SEGMENTS = {
    "upper_arm": ("shoulder", "elbow"),
    "lower_arm": ("elbow", "wrist"),
    "thigh": ("hip", "knee"),
    "shank": ("knee", "ankle"),
}
_CHAIN_NEIGHBOUR = {"upper_arm": "lower_arm", "lower_arm": "upper_arm", "thigh": "shank",
                    "shank": "thigh"}  # fmt: skip


def _blame(side, bad):
    """Markers to flag on one side's chains given which segments are bad."""
    out = []
    for first, second in (("upper_arm", "lower_arm"), ("thigh", "shank")):
        one, two = bad.get(first, False), bad.get(second, False)
        proximal, middle = _SEGMENTS[first]
        distal = _SEGMENTS[second][1]
        if one and two:
            out.append(f"{side}_{middle}")
        elif one:
            out.append(f"{side}_{proximal}")
        elif two:
            out.append(f"{side}_{distal}")
    return out


def _within(value, bounds):
    return value is None or bounds[0] <= value <= bounds[1]


def _ansur_measure(ansur, spec):
    value = ansur.columns[spec[0]].copy()
    if len(spec) == 3:
        value -= ansur.columns[spec[2]]
    return value


class _Body:
    """Markers, stature, midline and (optionally) surface of one subject."""

    def __init__(self, markers, stature, points):
        self.markers = dict(zip(MARKER_NAMES, markers))
        self.stature = stature
        if points is not None:
            points = np.asarray(points, dtype=np.float64)
            if points.ndim != 2 or points.shape[1] != 3:
                raise InputError(f"expected (n, 3) body points, got shape {points.shape}")
            # slices by height without sorting every point
            self._band = _height_bands(points[:, 2], SLICE_HALF)
        self.points = points
        # Two midlines, as a lean or a tilted head moves the upper body
        # sideways over the pelvis: the median of the head and the arms'
        # left/right midpoints, and that of the legs' joints (or, from the
        # surface, the middle of the legs at knee height), so that one
        # misplaced marker does not move either.
        mids = {
            joint: (self.markers[f"left_{joint}"][0] + self.markers[f"right_{joint}"][0]) / 2
            for joint in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle")
        }
        mids["head"] = self.markers["head"][0]
        self.midlines = {
            part: _finite_median([mids[j] for j in joints]) for part, joints in _PARTS.items()
        }
        if points is not None:
            legs = self.leg_centres(_KNEE_SLICE * stature, around=self.midlines["legs"])
            if legs is not None:
                self.midlines["legs"] = float(np.mean(legs))

    def __getitem__(self, name):
        return self.markers[name]

    def has(self, *names):
        return all(np.isfinite(self.markers[name]).all() for name in names)

    def lateral(self, name):
        """Signed distance from its part's midline, mm (positive to the subject's left)."""
        return self.markers[name][0] - self.midline(name)

    def midline(self, name):
        """x of the midline of the part (arms and head, or legs) a marker is on."""
        joint = name.rpartition("_")[2]
        return self.midlines["legs" if joint in _PARTS["legs"] else "upper"]

    def leg_centres(self, z, *, around):
        """(right, left) x of the two legs' middles at height z, or None.

        The two sections with most points, or the two halves of one section
        as wide as two legs (legs together).
        """
        xs = np.sort(self.slice(z)[:, 0])
        xs = xs[np.abs(xs - around) < _LEG_REACH * self.stature]
        sections = _sections(xs)
        if not sections:
            return None
        counts = [hi - lo for lo, hi in sections]
        best = sorted(np.argsort(counts)[-2:])
        if len(best) == 2:
            (a, b), (c, d) = (sections[i] for i in best)
            return (xs[a] + xs[b]) / 2, (xs[c] + xs[d]) / 2
        lo, hi = xs[sections[best[0]][0]], xs[sections[best[0]][1]]
        if hi - lo < 2 * SAME_LEG_GAP * self.stature:
            return None
        return (3 * lo + hi) / 4, (lo + 3 * hi) / 4

    def range(self, measure):
        """(low, high) mm of a joint-centre measure for this stature, with the slack."""
        low, _, high = ANSUR_RANGES[measure]
        scale, (off_low, off_high) = JOINT_OFFSETS[measure]
        return (
            scale * low * self.stature + off_low - SLACK,
            scale * high * self.stature + off_high + SLACK,
        )

    def typical(self, measure):
        """The median joint-centre measure for this stature, mm."""
        _, median, _ = ANSUR_RANGES[measure]
        scale, offsets = JOINT_OFFSETS[measure]
        return scale * median * self.stature + np.mean(offsets)

    def length(self, side, segment):
        a, b = (f"{side}_{joint}" for joint in _SEGMENTS[segment])
        if not self.has(a, b):
            return None
        return float(np.linalg.norm(self.markers[a] - self.markers[b]))

    def farther_from_typical_offset(self, joint, both=True):
        """Of a left/right pair, the one whose distance from the midline is less
        typical (both when both are out by more than the slack and ``both``)."""
        measure = {"hip": "hip_breadth", "shoulder": "shoulder_breadth"}[joint]
        half = self.typical(measure) / 2
        names = (f"left_{joint}", f"right_{joint}")
        off = [abs(abs(self.lateral(name)) - half) for name in names]
        if both and min(off) > SLACK + LATERAL_TOLERANCE * self.stature:
            return list(names)
        return [names[int(np.argmax(off))]]

    def off_its_leg(self, joint):
        """Of two knees (ankles) on one leg, the one away from its own side's line.

        Each side's expected lateral position is read from the leg's other
        joints (hip and ankle for a knee, hip and knee for an ankle).
        """
        errors = {}
        for side in ("left", "right"):
            hip, knee, ankle = (self.markers[f"{side}_{j}"] for j in ("hip", "knee", "ankle"))
            if joint == "knee":
                expected = _interpolate_x(hip, ankle, knee[2])
            else:
                expected = _interpolate_x(hip, knee, ankle[2])
            errors[f"{side}_{joint}"] = abs(self.markers[f"{side}_{joint}"][0] - expected)
        return [max(errors, key=errors.get)]

    def slice(self, z):
        """The points within :data:`SLICE_HALF` of height z."""
        return self.points[self._band(z - SLICE_HALF, z + SLICE_HALF)]

    def sections(self, z, *, near_y=None):
        """(k, 2) lateral extents of the body's sections at height z (gaps > SECTION_GAP),
        of the points within :data:`DEPTH_BAND` of stature of depth ``near_y`` if given."""
        cut = self.slice(z)
        if near_y is not None:
            cut = cut[np.abs(cut[:, 1] - near_y) < DEPTH_BAND * self.stature]
        xs = np.sort(cut[:, 0])
        return np.array([(xs[a], xs[b]) for a, b in _sections(xs)]).reshape(-1, 2)

    def section(self, marker, *, containing):
        """(lo, hi) of the section at the marker's height containing x = ``containing``."""
        for lo, hi in self.sections(marker[2]):
            if lo <= containing <= hi:
                return lo, hi
        return None

    def crotch(self):
        """Height of the crotch, or None: going down from the hips, the first
        slice whose legs' midline falls in a gap (None when the legs touch)."""
        top = min(self.markers[name][2] for name in ("left_hip", "right_hip"))
        if not np.isfinite(top):
            return None
        mid = self.midlines["legs"]
        for z in np.arange(top, _KNEE_SLICE * self.stature, -_CROTCH_STEP):
            sections = self.sections(z)
            if (
                len(sections)
                and not (
                    (sections[:, 0] - _CROTCH_STEP <= mid) & (mid <= sections[:, 1] + _CROTCH_STEP)
                ).any()
            ):
                return float(z)
        return None

    def shoulder_top(self, name):
        """Height of the top of the shoulder beside a shoulder marker, or None.

        The highest body points (98th percentile) within 0.075-0.12 of
        stature of the midline on the marker's side, below the neck: the
        acromion region (the head and neck are narrower than that, the arm
        starts at its outer end).
        """
        sign = 1.0 if name.startswith("left") else -1.0
        lateral = sign * (self.points[:, 0] - self.midline(name))
        cap = ANSUR_RANGES["shoulder_height"][2] * self.stature + 60.0
        band = (lateral > 0.075 * self.stature) & (lateral < 0.12 * self.stature)
        band &= self.points[:, 2] < cap
        if band.sum() < 20:
            return None
        return float(np.percentile(self.points[band, 2], 98.0))

    def shoulder_depths(self):
        """(name, depth below the top of the shoulder as a share of stature) per shoulder."""
        out = []
        for name in ("left_shoulder", "right_shoulder"):
            if self.has(name):
                top = self.shoulder_top(name)
                if top is not None:
                    out.append((name, (top - self.markers[name][2]) / self.stature))
        return out


def _sections(xs):
    """(start, end) indices of the runs of sorted xs without a gap > SECTION_GAP;
    a run needs a few points (a stray point is no limb)."""
    if len(xs) < 10:
        return []
    breaks = np.flatnonzero(np.diff(xs) > SECTION_GAP)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [len(xs) - 1]])
    return [(int(a), int(b)) for a, b in zip(starts, ends) if b - a >= 5]


def _finite_median(values):
    values = [v for v in values if np.isfinite(v)]
    return float(np.median(values)) if values else 0.0


def _interpolate_x(a, b, z):
    """x of the line through a and b at height z."""
    if abs(a[2] - b[2]) < 1e-6:
        return (a[0] + b[0]) / 2
    t = (z - a[2]) / (b[2] - a[2])
    return a[0] + t * (b[0] - a[0])
