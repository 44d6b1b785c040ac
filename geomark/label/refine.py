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

from ..markers import FLAG_INFERRED, MARKER_NAMES, other_side, side_sign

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
#: The neighbours a joint lies between, on the same side (thesis §3.3.4).
_BETWEEN = {"elbow": ("shoulder", "wrist"), "knee": ("hip", "ankle")}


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
        other = other_side(side)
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
    return np.array([height, midline + side_sign(side) * lateral])
