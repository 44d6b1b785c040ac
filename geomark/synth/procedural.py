"""A procedural standing body with known joint centres (no torch or anny needed).

The body is a union of capsules and axis-aligned ellipsoids in the CAESAR
frame (millimetres, z up, x towards the subject's left, y towards the
subject's back, floor at z = 0): legs apart, arms abducted, torso, neck and
head. Its surface is sampled uniformly by area, so the points look like a
clean laser scan whose joint centres - and so its 13 markers - are known
exactly.

The joints are those of a real adult drawn from ANSUR II
(:func:`geomark.ansur.load_ansur`), independent of the marker estimators'
own assumptions: ankle, knee and hip at the person's lateral malleolus,
lateral femoral epicondyle and trochanterion heights, the head at the
tragion (``tragiontopofhead`` below the vertex), the shoulder joint 17 % of
the upper arm below the acromion (DESIGN.md's truth rule; acromial height,
half the biacromial breadth), elbow, wrist and fingertips at the person's
acromion-radiale, radiale-stylion and hand lengths down the arm, and hip
joint centres 0.36 of the bicristal breadth from the midline (the
pelvic-frame rule of :mod:`geomark.truth`). The soft tissue - capsule and
ellipsoid radii - is a fixed fraction of stature: it only needs to be
plausible.

Examples
--------
>>> body = make_body(5_000, rng=0)
>>> body.points.shape, body.truth.units
((5000, 3), 'mm')
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._validation import check_rng
from ..ansur import load_ansur
from ..errors import InputError
from ..markers import MARKER_NAMES, SIDES, MarkerSet, side_sign
from ..units import check_units, mm_per_unit

#: Parts a sampled point can come from, per side where sided.
_FOREARM_PARTS = {"left": ("left_forearm", "left_hand"), "right": ("right_forearm", "right_hand")}
#: The ANSUR II columns the joints come from (mm).
ANSUR_COLUMNS = (
    "stature",
    "lateralmalleolusheight",
    "lateralfemoralepicondyleheight",
    "trochanterionheight",
    "acromialheight",
    "biacromialbreadth",
    "bicristalbreadth",
    "hipbreadth",
    "acromionradialelength",
    "radialestylionlength",
    "handlength",
    "tragiontopofhead",
    "headbreadth",
    "headlength",
)


@dataclasses.dataclass
class Body:
    """A sampled procedural body.

    Attributes
    ----------
    points : (n, 3) float
        Surface points (CAESAR frame) including any noise, outliers,
        platform, rotation and unit change that were asked for.
    truth : MarkerSet
        The 13 joint-centre markers in the same frame and units as ``points``;
        its frame holds the stature (in those units).
    parts : (n,) object
        Name of the primitive each point was sampled from (``"noise"`` for
        outliers, ``"platform"`` for the platform).
    stature : float
        Height of the body in mm.
    person : int
        Row of ANSUR II whose proportions the body has.
    """

    points: np.ndarray
    truth: MarkerSet
    parts: np.ndarray
    stature: float
    person: int


def make_body(
    n_points=60_000,
    *,
    person=None,
    stature=None,
    arm_abduction=25.0,
    leg_spread=0.09,
    missing=(),
    noise=0.0,
    outliers=0.0,
    platform=False,
    yaw=0.0,
    units="mm",
    rng=None,
):
    """Sample a standing body made of capsules and ellipsoids.

    Parameters
    ----------
    n_points : int
        Number of surface points on the body (outliers and platform extra).
    person : int, optional
        Row of ANSUR II to take the proportions of; drawn from ``rng`` when
        not given.
    stature : float, optional
        Height in mm, floor to top of head: the person's own by default, else
        the person's proportions scaled to it.
    arm_abduction : float
        Angle of both arms from the vertical in degrees (CAESAR pose: 15-35).
    leg_spread : float
        Lateral distance of each ankle from the midline, as a fraction of
        stature.
    missing : sequence of str
        ``"left_forearm"`` / ``"right_forearm"``: drop that forearm and hand.
    noise : float
        Standard deviation of Gaussian noise added to every coordinate, mm.
    outliers : float
        Fraction of ``n_points`` added as uniform outliers around the body.
    platform : bool
        Add a 800 x 800 mm platform under the feet (top at z = 0).
    yaw : float
        Rotate everything about the vertical axis by this angle in degrees.
    units : {"mm", "cm", "m"}
        Units of the returned points and truth.
    rng : int or numpy.random.Generator, optional
        Seed for everything random.

    Returns
    -------
    Body
    """
    rng = check_rng(rng)
    table = load_ansur()
    if person is None:
        person = int(rng.integers(len(table)))
    if not isinstance(person, (int, np.integer)) or not 0 <= person < len(table):
        raise InputError(
            f"expected person as a row of ANSUR II in [0, {len(table)}), got {person!r}"
        )
    measures = {name: float(table.columns[name][person]) for name in ANSUR_COLUMNS}
    h = measures["stature"] if stature is None else float(stature)
    if not (h > 0 and np.isfinite(h)):
        raise InputError(f"expected stature as a height > 0 in mm, got {stature!r}")
    scale = mm_per_unit(check_units(units))
    fractions = {name: value / measures["stature"] for name, value in measures.items()}
    joints = _joints(h, fractions, np.radians(arm_abduction), leg_spread)
    prims = _primitives(h, fractions, joints)
    points, parts = _sample_union(prims, n_points, rng)
    for name in missing:
        side = name.split("_")[0]
        keep = ~np.isin(parts, _FOREARM_PARTS[side])
        points, parts = points[keep], parts[keep]
    if noise:
        points = points + rng.normal(scale=noise, size=points.shape)
    extra, extra_parts = [], []
    if outliers:
        lo, hi = points.min(axis=0) - 100.0, points.max(axis=0) + 100.0
        extra.append(rng.uniform(lo, hi, size=(int(round(outliers * n_points)), 3)))
        extra_parts.append(np.full(len(extra[-1]), "noise", dtype=object))
    if platform:
        extra.append(_platform(rng, n_points // 10))
        extra_parts.append(np.full(len(extra[-1]), "platform", dtype=object))
    points = np.concatenate([points, *extra])
    parts = np.concatenate([parts, *extra_parts])
    markers = np.array([joints[name] for name in MARKER_NAMES])
    if yaw:
        c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        points, markers = points @ rot.T, markers @ rot.T
    truth = MarkerSet.from_array(
        markers / scale, units=units, method="truth", scan="body", frame={"stature": h / scale}
    )
    return Body(points / scale, truth, parts, h, person)


def _joints(h, f, abduction, spread):
    """Joint centres (mm) of the body, keyed by marker name plus helpers."""
    joints = {"head": np.array([0.0, 0.0, (1.0 - f["tragiontopofhead"]) * h])}
    down_out = np.array([np.sin(abduction), 0.0, -np.cos(abduction)])
    upper, forearm, hand = (
        f[name] * h for name in ("acromionradialelength", "radialestylionlength", "handlength")
    )
    for side in SIDES:
        sign = side_sign(side)
        hip = np.array([sign * 0.36 * f["bicristalbreadth"] * h, 0.0, f["trochanterionheight"] * h])
        ankle = np.array([sign * spread * h, 0.0, f["lateralmalleolusheight"] * h])
        # the knee sits on the straight hip-ankle line (a straight leg)
        t = (hip[2] - f["lateralfemoralepicondyleheight"] * h) / (hip[2] - ankle[2])
        acromion = np.array([sign * f["biacromialbreadth"] * h / 2, 0.0, f["acromialheight"] * h])
        arm = down_out * np.array([sign, 1.0, 1.0])
        elbow = acromion + upper * arm
        wrist = elbow + forearm * arm
        joints |= {
            f"{side}_hip": hip,
            f"{side}_knee": hip + t * (ankle - hip),
            f"{side}_ankle": ankle,
            f"{side}_shoulder": acromion - [0.0, 0.0, 0.17 * upper],
            f"{side}_elbow": elbow,
            f"{side}_wrist": wrist,
            f"{side}_fingertip": wrist + hand * arm,
        }
    return joints


def _primitives(h, f, j):
    """(name, kind, parameters) of the body's capsules and ellipsoids."""
    hip_z = j["left_hip"][2]
    head = j["head"]
    head_axes = np.array([f["headbreadth"] / 2, f["headlength"] / 2, f["tragiontopofhead"]]) * h
    prims = [
        ("torso", "ellipsoid", (np.array([0.0, 0.0, 0.655 * h]), np.array([0.1, 0.07, 0.19]) * h)),
        # the buttocks put the pelvis' bulk behind the hip joints (+y)
        (
            "pelvis",
            "ellipsoid",
            (
                np.array([0.0, 0.035 * h, hip_z + 0.02 * h]),
                np.array([f["hipbreadth"] / 2, 0.08, 0.08]) * h,
            ),
        ),
        ("neck", "capsule", (np.array([0, 0, 0.80 * h]), head - [0, 0, 0.05 * h], 0.032 * h)),
        ("head", "ellipsoid", (head, head_axes)),
        ("shoulders", "capsule", (j["right_shoulder"], j["left_shoulder"], 0.032 * h)),
    ]
    for side in SIDES:
        ankle = j[f"{side}_ankle"]
        prims += [
            (f"{side}_thigh", "capsule", (j[f"{side}_hip"], j[f"{side}_knee"], 0.042 * h)),
            (f"{side}_shank", "capsule", (j[f"{side}_knee"], ankle, 0.032 * h)),
            (
                f"{side}_foot",
                "ellipsoid",
                (
                    # its sole on the floor
                    np.array([ankle[0], ankle[1] - 0.045 * h, 0.025 * h]),
                    np.array([0.025, 0.075, 0.025]) * h,
                ),
            ),
            (f"{side}_upper_arm", "capsule", (j[f"{side}_shoulder"], j[f"{side}_elbow"], 0.03 * h)),
            (f"{side}_forearm", "capsule", (j[f"{side}_elbow"], j[f"{side}_wrist"], 0.022 * h)),
            (f"{side}_hand", "capsule", (j[f"{side}_wrist"], j[f"{side}_fingertip"], 0.02 * h)),
        ]
    return prims


def _sample_union(prims, n_points, rng):
    """Area-uniform samples of the union's surface, with the part of each."""
    areas = np.array([_area(kind, params) for _, kind, params in prims])
    # oversample: points inside another primitive are not on the union's surface
    counts = rng.multinomial(int(2.0 * n_points), areas / areas.sum())
    points, parts = [], []
    for (name, kind, params), count in zip(prims, counts):
        p = (
            _sample_capsule(params, count, rng)
            if kind == "capsule"
            else _sample_ellipsoid(params, count, rng)
        )
        inside = np.zeros(len(p), dtype=bool)
        for other, kind2, params2 in prims:
            if other != name:
                inside |= _inside(kind2, params2, p)
        points.append(p[~inside])
        parts.append(np.full(int((~inside).sum()), name, dtype=object))
    points, parts = np.concatenate(points), np.concatenate(parts)
    pick = rng.choice(len(points), size=min(n_points, len(points)), replace=False)
    pick.sort()
    return points[pick], parts[pick]


def _area(kind, params):
    if kind == "capsule":
        a, b, r = params
        return 2 * np.pi * r * np.linalg.norm(b - a) + 4 * np.pi * r**2
    # Knud Thomsen's approximation of an ellipsoid's area (within ~1 %)
    a, b, c = params[1]
    p = 1.6075
    return 4 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3) ** (1 / p)


def _sample_capsule(params, count, rng):
    a, b, r = params
    axis = b - a
    length = np.linalg.norm(axis)
    w = axis / length
    u = np.cross(w, [1.0, 0.0, 0.0] if abs(w[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    # cylinder and the two hemispheres (one sphere split by the axis) by area
    n_cyl = rng.binomial(count, length / (length + 2 * r))
    t = rng.uniform(0, length, n_cyl)
    phi = rng.uniform(0, 2 * np.pi, n_cyl)
    cyl = a + np.outer(t, w) + r * (np.outer(np.cos(phi), u) + np.outer(np.sin(phi), v))
    d = _unit_vectors(count - n_cyl, rng)
    along = d @ w
    sphere = np.where(along[:, None] >= 0, b, a) + r * d
    return np.concatenate([cyl, sphere])


def _sample_ellipsoid(params, count, rng):
    centre, axes = params
    # rejection on the area element turns uniform sphere directions into
    # area-uniform ellipsoid points
    d = _unit_vectors(4 * count, rng)
    element = np.linalg.norm(d / axes, axis=1) * np.prod(axes)
    keep = rng.uniform(0, element.max(), len(d)) < element
    return (centre + d[keep] * axes)[:count]


def _unit_vectors(count, rng):
    d = rng.normal(size=(count, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _inside(kind, params, p):
    if kind == "capsule":
        a, b, r = params
        axis = b - a
        t = np.clip((p - a) @ axis / (axis @ axis), 0.0, 1.0)
        return np.linalg.norm(p - (a + t[:, None] * axis), axis=1) < r * (1 - 1e-9)
    centre, axes = params
    return (((p - centre) / axes) ** 2).sum(axis=1) < 1 - 1e-9


def _platform(rng, count):
    """The top and rim of a square scanner platform whose top is the floor."""
    top = np.column_stack([rng.uniform(-400, 400, (count, 2)), np.zeros(count)])
    rim = rng.uniform(-400, 400, (count // 4, 3))
    rim[:, 2] = rng.uniform(-60, 0, len(rim))
    side = rng.integers(0, 2, len(rim))
    rim[np.arange(len(rim)), side] = np.sign(rim[np.arange(len(rim)), side]) * 400
    return np.concatenate([top, rim])
