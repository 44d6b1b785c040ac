"""The arms: shoulders, elbows and wrists (thesis §3.3.4 and geomark's refinements).

All arm placement lives here, in the normalised coronal space of
:mod:`geomark.project` (column 0 height, column 1 lateral, + = subject's
left). :func:`place_arms` is what :func:`geomark.label.label_markers` calls;
the rest are its steps:

* the thesis' rule, :func:`arm_joints`: the centres of an arm, top first,
  are shoulder, elbow and wrist;
* geomark's shoulders: the arm's straight lower part (:func:`arm_axis`)
  followed up until it leaves the top of the shoulder
  (:func:`shoulder_from_hull`), or a fraction of the shoulders' width
  (:func:`shoulder_by_width`);
* geomark's elbows and wrists: segment proportions along the arm's path
  from the shoulder to the fingertips (:func:`arm_path`,
  :func:`arm_by_proportions`), with :func:`visible_arm_joints` deciding
  which joints a truncated arm shows.
"""

from __future__ import annotations

import numpy as np
import shapely

from ..markers import SIDES, other_side
from ..shape.polyline import (
    arc_lengths,
    extend_polyline,
    extend_to_height,
    point_along,
    polyline_coordinates,
    polyline_length,
)
from .refine import mirror
from .rules import across_body

#: How close to the (extended) arm line a centre must be to count as an arm
#: centre (normalised units; the arm is about 0.06 wide).
ARM_NODE_DISTANCE = 0.05
#: The joints of an arm, from the shoulder down (thesis §3.3.4: three nodes).
ARM_JOINTS = ("shoulder", "elbow", "wrist")
#: Shoulder markers lie this fraction of the way from the midline to the side
#: of the shoulders at :data:`SHOULDER_HEIGHT`: means over 40 geomark.synth
#: calibration subjects (seed 123) with landmark truth (0.80 +- 0.035 at
#: height 0.807 +- 0.009; the acromion is the shoulder's lateral corner, under
#: a few cm of deltoid).
SHOULDER_WIDTH_FRACTION = 0.80
SHOULDER_HEIGHT = 0.805
#: Distance of the shoulder joint below the top of the shoulder, along the
#: arm's line (normalised units; see :func:`shoulder_from_hull`).
SHOULDER_DEPTH = 0.04
#: Highest a shoulder joint found along the arm's axis may lie (normalised
#: height): the acromion is at ~0.82 of stature; higher is the neck or head.
MAX_SHOULDER_HEIGHT = 0.86
#: Largest height difference (normalised) accepted between a shoulder found by
#: climbing a mirrored arm axis and the other, measured shoulder: ~35 mm.
MAX_SHOULDER_DROP = 0.02
#: Length of an arm's skeleton, from the hand, that is straight (hand and
#: forearm: 0.25 of stature, Drillis & Contini 1966) and gives its direction.
ARM_AXIS_LENGTH = 0.2
#: The hand's rounded tip, left out of the arm's direction fit.
ARM_TIP_LENGTH = 0.04
#: An arm line shorter than this (a stump, or an arm held so close that it
#: meets the torso in the coronal plane above the forearm) has no reliable
#: direction of its own; the other arm's, mirrored, is followed to find its
#: shoulder when that one is long enough.
MIN_ARM_DIRECTION_LENGTH = 0.18
#: An arm whose line, hand to shoulder, is shorter than this (normalised; the
#: wrist lies about 0.33 below the shoulder along the arm) lacks its hand; one
#: shorter than the second value lacks its forearm and elbow too.
WRIST_REACH = 0.30
ELBOW_REACH = 0.17
#: ... or when it is this much shorter than the other arm.
REACH_RATIO = 0.7
#: Where elbow and wrist lie along the arm, as fractions of its length from
#: the shoulder marker to the fingertips. Segment lengths after Drillis &
#: Contini (1966) - upper arm (acromion to elbow) 0.186, forearm 0.146, hand
#: 0.108 of stature, with the shoulder marker 17 % of the upper arm below the
#: acromion (DESIGN.md, Rab et al. 2002) - give the wrist at 0.74, as
#: measured (0.746 +- 0.016) on 40 geomark.synth calibration subjects with
#: landmark truth (seed 123); the elbow they would put at 0.38 is measured at
#: 0.317 +- 0.028 (the humeral epicondyles lie above the flexion crease, and
#: the fingers of a relaxed hand curl), and the measurement is used.
_UPPER_ARM = 0.83 * 0.186
WRIST_FRACTION = (_UPPER_ARM + 0.146) / (_UPPER_ARM + 0.146 + 0.108)
ELBOW_FRACTION = 0.32


def place_arms(centres, parts, hull, rules):
    """Shoulders, elbows and wrists of the arms that were found.

    Parameters
    ----------
    centres : (p, 2) float
        The segmenter's centres inside the hull.
    parts : dict
        From :func:`geomark.label.rules.body_parts`.
    hull : shapely Polygon or MultiPolygon or None
        The alpha hull with its holes filled; None leaves the shoulders to
        the centres.
    rules : geomark.label.LabelRules

    Returns
    -------
    dict of str to (2,) float
        The arm markers found (``"left_shoulder"``, ...).
    """
    midline = parts["midline"]
    lines = {side: parts[f"{side}_arm"] for side in SIDES if f"{side}_arm" in parts}
    axes = {side: arm_axis(line) for side, line in lines.items()}
    # an arm whose skeleton runs from the hand well up the forearm shows its
    # own direction
    straight = {
        side
        for side, line in lines.items()
        if polyline_length(line) >= MIN_ARM_DIRECTION_LENGTH and axes[side][1] is not None
    }
    shoulders = {}
    if hull is not None and (rules.shoulder_rule == "width" or not straight):
        shoulders = {side: shoulder_by_width(hull, midline, side) for side in SIDES}
    elif hull is not None:
        for side in straight:
            shoulders[side] = shoulder_from_hull(*axes[side], hull)
            if shoulders[side][0] > MAX_SHOULDER_HEIGHT:
                # a steep arm axis on broad, muscular shoulders runs on through
                # the neck and leaves the silhouette at the head: take the
                # shoulder from the body's width instead
                shoulders[side] = shoulder_by_width(hull, midline, side)
        for side in SIDES:
            other = other_side(side)
            # a stump, an arm that meets the torso low, or no arm at all: the
            # shoulders are symmetric, so climb the other arm's axis, mirrored,
            # from below the mirrored shoulder, to this side's shoulder top
            if side not in straight and shoulders.get(other) is not None:
                shoulders[side] = _climb_mirrored(shoulders[other], axes[other][1], midline, hull)
    shoulders = {side: point for side, point in shoulders.items() if point is not None}
    found = {f"{side}_shoulder": point for side, point in shoulders.items()}
    reaches = {
        side: polyline_length(arm_path(lines[side], shoulders[side]))
        if side in shoulders
        else polyline_length(extend_polyline(lines[side], rules.arm_extension))
        for side in lines
    }
    for side in SIDES:
        if side not in lines:
            continue
        other = other_side(side)
        visible = visible_arm_joints(reaches[side], reaches.get(other))
        shoulder = shoulders.get(side)
        if rules.arm_rule == "proportions" and shoulder is not None:
            full = reaches[side]
            if "wrist" not in visible and other in reaches:
                full = reaches[other]
            joints = arm_by_proportions(arm_path(lines[side], shoulder), full, joints=visible)
        else:
            joints = arm_joints(centres, lines[side], joints=visible, extension=rules.arm_extension)
            if shoulder is not None:
                joints["shoulder"] = shoulder
        found |= {f"{side}_{joint}": point for joint, point in joints.items()}
    return found


def visible_arm_joints(reach, other_reach=None):
    """Which joints of an arm the scan shows, from the length of its line.

    Parameters
    ----------
    reach : float
        Length of the arm's (extended) skeleton line.
    other_reach : float, optional
        The same for the other arm, when it was found.

    Returns
    -------
    tuple of str
        A prefix of ``("shoulder", "elbow", "wrist")``.
    """
    short = other_reach is not None and reach < REACH_RATIO * other_reach
    if reach < ELBOW_REACH:
        return ("shoulder",)
    if reach < WRIST_REACH or short:
        return ("shoulder", "elbow")
    return ("shoulder", "elbow", "wrist")


def arm_by_proportions(path, reach, *, joints=ARM_JOINTS):
    """Arm joints at the segment proportions along the arm, shoulder to fingertips.

    The segment proportions (:data:`ELBOW_FRACTION`, :data:`WRIST_FRACTION`)
    put the elbow at 0.32 and the wrist at 0.74 of the arm's length from the
    shoulder marker; following the arm's own path (its skeleton below the
    armpit) rather than a straight line keeps a slightly bent arm's wrist
    inside the arm.

    Parameters
    ----------
    path : (j, 2) float
        The arm from the shoulder marker to the fingertips (:func:`arm_path`).
    reach : float
        Length of the whole arm (the path's length, or the other arm's when
        this one is truncated: joints beyond the path's end stay at its end).
    joints : tuple of str
        The joints to place.

    Returns
    -------
    dict of str to (2,) float
    """
    path = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    arc = arc_lengths(path)
    fractions = {"shoulder": 0.0, "elbow": ELBOW_FRACTION, "wrist": WRIST_FRACTION}
    return {joint: point_along(path, arc, fractions[joint] * reach) for joint in joints}


def arm_joints(centres, arm_line, *, joints=ARM_JOINTS, extension, max_distance=ARM_NODE_DISTANCE):
    """Shoulder, elbow and wrist from the centres of one arm (thesis §3.3.4).

    The thesis labels the lattice nodes of an arm - from the shoulder down,
    shoulder, elbow and wrist - and centres them on the skeleton. It has
    three nodes per arm; which three, when an arm holds more, it leaves
    open. Here the top node is the shoulder and, going down the arm, the
    node nearest each joint's place by the segment proportions
    (:data:`ELBOW_FRACTION`, :data:`WRIST_FRACTION` of the way from the top
    node to the hand's tip) is that joint - the search the thesis makes for
    the knees and hips at their anthropometric heights. The arm's skeleton
    stops at the armpit, where the arm meets the torso in the coronal plane,
    so it is extended inwards along the arm's direction by ``extension`` to
    reach the shoulder.

    Parameters
    ----------
    centres : (p, 2) float
        All centres inside the hull.
    arm_line : (j, 2) float
        The arm's skeleton polyline from the hand inwards.
    joints : tuple of str
        The joints the arm shows, top first (a truncated arm shows fewer;
        see :func:`visible_arm_joints`).
    extension : float
        Length added to the arm line beyond the armpit (and more, straight
        on, if it still ends below :data:`SHOULDER_HEIGHT`).
    max_distance : float
        Centres further than this from the extended arm line are not on the arm.

    Returns
    -------
    dict of str to (2,) float
        The joints found, each on the extended line. An arm with fewer
        centres than joints gives the top one as the shoulder and the others
        to the joints nearest them.
    """
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    line = arm_line_to_shoulder(arm_line, extension=extension)
    if not len(centres) or not len(line):
        return {}
    along, dist, feet = polyline_coordinates(centres, line)
    near = np.flatnonzero(dist <= max_distance)
    if not len(near):
        return {}
    # along runs from the hand (0) inwards: the top centre is furthest along
    near = near[np.argsort(-along[near])]
    top, length = near[0], along[near[0]]
    wanted = {"shoulder": 0.0, "elbow": ELBOW_FRACTION, "wrist": WRIST_FRACTION}
    found, free = {"shoulder": feet[top]}, list(near[1:])
    # the lowest joint first: the hand's end of the arm is the better defined
    for joint in sorted(joints[1:], key=wanted.get, reverse=True):
        if not free:
            break
        target = length * (1.0 - wanted[joint])
        best = min(free, key=lambda i: abs(along[i] - target))
        found[joint] = feet[best]
        free = [i for i in free if along[i] > along[best]]
    return found


def arm_line_to_shoulder(arm_line, *, extension=0.12):
    """An arm's skeleton line continued past the armpit towards the shoulder.

    The line is extended straight on by ``extension`` and, if it still ends
    below :data:`SHOULDER_HEIGHT` (an arm held close meets the torso low in
    the coronal plane), on up to that height.

    Parameters
    ----------
    arm_line : (j, 2) float
        From the hand inwards.
    extension : float

    Returns
    -------
    (k, 2) float
    """
    return extend_to_height(extend_polyline(arm_line, extension), SHOULDER_HEIGHT)


def arm_axis(arm_line, *, length=ARM_AXIS_LENGTH):
    """The straight lower part of an arm: a point on it and its direction.

    The arm's skeleton is straight from the hand up to the armpit; above,
    it bends into the torso (the Voronoi axis runs on to the neck, the
    scan-line axis joins the torso sideways). Its first ``length`` from the
    extremity gives the arm's direction.

    Parameters
    ----------
    arm_line : (j, 2) float
        The arm's skeleton polyline from the hand inwards.
    length : float
        Arc length of the part used.

    Returns
    -------
    start : (2,) float
        The point of the line ``length`` from its extremity (its end when it
        is shorter).
    direction : (2,) float or None
        Unit vector of the straight-line fit of the part, pointing from the
        extremity towards ``start``; None for a line with no length.
    """
    arm_line = np.asarray(arm_line, dtype=np.float64).reshape(-1, 2)
    arc = arc_lengths(arm_line)
    target = min(length, arc[-1])
    start = point_along(arm_line, arc, target)
    # a straight-line fit of the part, leaving out the rounded tip of the
    # hand, whose cross-sections are not centred on the arm's axis
    part = arm_line[(arc >= ARM_TIP_LENGTH * target / length) & (arc <= target)]
    if len(part) < 2 or not target > 0:
        return start, None
    direction = np.linalg.svd(part - part.mean(axis=0), full_matrices=False)[2][0]
    if direction @ (start - arm_line[0]) < 0:
        direction = -direction
    return start, direction


def arm_path(arm_line, shoulder, *, length=ARM_AXIS_LENGTH):
    """The arm from the shoulder marker to the fingertips, as a polyline.

    The straight piece from the shoulder down the arm's axis to the point
    :func:`arm_axis` starts from, then the arm's skeleton down to its
    extremity.

    Parameters
    ----------
    arm_line : (j, 2) float
        The arm's skeleton from the hand inwards.
    shoulder : (2,) float
    length : float
        As for :func:`arm_axis`.

    Returns
    -------
    (k, 2) float
    """
    arm_line = np.asarray(arm_line, dtype=np.float64).reshape(-1, 2)
    start, _ = arm_axis(arm_line, length=length)
    arc = arc_lengths(arm_line)
    lower = arm_line[arc < min(length, arc[-1])][::-1]
    return np.vstack([np.asarray(shoulder, dtype=np.float64), start, lower])


def shoulder_from_hull(
    start, direction, hull, *, depth=SHOULDER_DEPTH, step=0.0025, max_length=0.5
):
    """Shoulder joint: on the arm's axis, ``depth`` inside the top of the shoulder.

    The arm's axis (:func:`arm_axis`) is followed up, straight on past the
    armpit, until it leaves the hull at the top of the shoulder; the joint
    centre lies ``depth`` back along it (the acromion sits ~0.03 of stature
    above the joint centre, DESIGN.md's truth rule, plus the soft tissue
    above it).

    Parameters
    ----------
    start : (2,) float
        A point of the arm's axis inside the hull.
    direction : (2,) float
        Unit direction of the axis, towards the shoulder.
    hull : shapely Polygon or MultiPolygon
        The body's alpha hull.
    depth : float
        Distance back from the exit point.
    step, max_length : float
        Sampling step and longest distance followed.

    Returns
    -------
    (2,) float
    """
    start, direction = np.asarray([start, direction], dtype=np.float64)
    t = np.arange(step, max_length, step)
    ray = start + t[:, None] * direction
    exits = np.flatnonzero(~shapely.contains_xy(hull, ray[:, 0], ray[:, 1]))
    length = t[exits[0]] if len(exits) else max_length
    return start + max(length - depth, 0.0) * direction


def shoulder_by_width(hull, midline, side):
    """Shoulder at :data:`SHOULDER_WIDTH_FRACTION` of the shoulders' half-width.

    Returns
    -------
    (2,) float, or None when the midline at :data:`SHOULDER_HEIGHT` is outside the hull
    """
    return across_body(hull, SHOULDER_HEIGHT, midline, side, fraction=SHOULDER_WIDTH_FRACTION)


def _climb_mirrored(other_shoulder, other_direction, midline, hull):
    """A shoulder climbed to along the other arm's axis, mirrored.

    From a little below the mirrored shoulder; when the gap under this arm is
    closed the climb can start outside the body or stop well below the
    shoulder, and the mirrored shoulder is then the better guess (shoulders
    are level in CAESAR pose).
    """
    direction = other_direction * [1.0, -1.0]
    mirrored = mirror(other_shoulder, midline)
    start = mirrored - 0.1 * direction
    climbed = (
        shoulder_from_hull(start, direction, hull) if shapely.contains_xy(hull, *start) else None
    )
    too_low = climbed is None or climbed[0] < mirrored[0] - MAX_SHOULDER_DROP
    return mirrored if too_low else climbed
