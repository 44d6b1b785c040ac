"""Refinement of labelled markers: fill-ins for parts that were not seen.

Thesis §3.3.4 completes a body whose scan lacks a part: a missing ankle,
elbow or wrist is placed from the same joint on the other side (mirrored
about the body's midline) or between its neighbours on the same limb.
geomark adds a last resort so that all 13 markers are always given: a joint
that neither rule can place is put at its typical position for a standing
person (:data:`TYPICAL_POSITIONS`). Every filled-in marker is flagged
:data:`~geomark.markers.FLAG_INFERRED`.

Markers here are (2,) float in the normalised coronal space of
:mod:`geomark.project`, keyed by the names of
:data:`~geomark.markers.MARKER_NAMES`; ``None`` marks a marker not found.
"""

from __future__ import annotations

import numpy as np

from ..markers import FLAG_INFERRED, MARKER_NAMES

#: (height, lateral towards the subject's left) of each joint of a standing
#: person in CAESAR pose, as fractions of stature: heights after the segment
#: proportions of Drillis & Contini (1966), lateral offsets for legs a little
#: apart and arms abducted about 25 degrees.
TYPICAL_POSITIONS = {
    "head": (0.935, 0.0),
    "shoulder": (0.80, 0.105),
    "elbow": (0.63, 0.18),
    "wrist": (0.485, 0.24),
    "hip": (0.49, 0.05),
    "knee": (0.285, 0.07),
    "ankle": (0.043, 0.09),
}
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
#: The neighbours a joint lies between, on the same side (thesis §3.3.4).
_BETWEEN = {"elbow": ("shoulder", "wrist"), "knee": ("hip", "ankle")}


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


def arm_by_proportions(path, reach, *, joints=("shoulder", "elbow", "wrist")):
    """Arm joints at the segment proportions along the arm, shoulder to fingertips.

    The segment proportions (:data:`ELBOW_FRACTION`, :data:`WRIST_FRACTION`)
    put the elbow at 0.32 and the wrist at 0.74 of the arm's length from the
    shoulder marker; following the arm's own path (its skeleton below the
    armpit) rather than a straight line keeps a slightly bent arm's wrist
    inside the arm.

    Parameters
    ----------
    path : (j, 2) float
        The arm from the shoulder marker to the fingertips (see
        :func:`geomark.label.rules.arm_path`).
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
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    fractions = {"shoulder": 0.0, "elbow": ELBOW_FRACTION, "wrist": WRIST_FRACTION}
    return {
        joint: np.array([np.interp(fractions[joint] * reach, arc, path[:, k]) for k in range(2)])
        for joint in joints
    }


def fill_missing(markers, *, midline=0.0, flags=None):
    """Place every marker that is ``None``; flag the ones placed.

    Parameters
    ----------
    markers : dict of str to (2,) float or None
        Markers found so far (names of :data:`MARKER_NAMES`; absent names
        count as not found).
    midline : float
        Lateral position of the body's midline, the mirror of the sides.
    flags : dict of str to list of str, optional
        Flags to extend in place; a new dict when not given.

    Returns
    -------
    markers : dict of str to (2,) float
        All 13 markers.
    flags : dict of str to list of str
    """
    markers = {name: markers.get(name) for name in MARKER_NAMES}
    flags = {name: [] for name in MARKER_NAMES} if flags is None else flags
    for name in MARKER_NAMES:
        flags.setdefault(name, [])
    filled = [name for name in MARKER_NAMES if markers[name] is None]
    for name in filled:
        side, _, joint = name.rpartition("_")
        if joint in _BETWEEN:
            above, below = (markers[f"{side}_{n}"] for n in _BETWEEN[joint])
            if above is not None and below is not None:
                markers[name] = (np.asarray(above) + np.asarray(below)) / 2
    for name in filled:
        side, _, joint = name.rpartition("_")
        other = {"left": "right", "right": "left"}.get(side)
        if markers[name] is None and other and markers[f"{other}_{joint}"] is not None:
            markers[name] = mirror(markers[f"{other}_{joint}"], midline)
    for name in filled:
        if markers[name] is None:
            markers[name] = typical_position(name, midline=midline)
        flags[name].append(FLAG_INFERRED)
    return {name: np.asarray(markers[name], dtype=np.float64) for name in MARKER_NAMES}, flags


def mirror(point, midline=0.0):
    """(2,) float : ``point`` reflected across the lateral position ``midline``."""
    point = np.asarray(point, dtype=np.float64)
    return np.array([point[0], 2.0 * midline - point[1]])


def typical_position(name, *, midline=0.0):
    """(2,) float : typical normalised position of marker ``name``."""
    side, _, joint = name.rpartition("_")
    height, lateral = TYPICAL_POSITIONS[joint]
    sign = {"left": 1.0, "right": -1.0}.get(side, 0.0)
    return np.array([height, midline + sign * lateral])
