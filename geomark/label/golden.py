"""Labelling of the golden method: markers at proportional heights, snapped to the skeleton.

The thesis' future work (§5) removes the SOM: every marker starts at a
height that is a fixed fraction of stature - the golden-section idea of
§2.3.6, that the body's points divide its height in constant proportions -
and is snapped to the medial axis of the alpha hull, on the limb it belongs
to. Nothing here reads a segmenter's centres, and no height is fitted to
any population: :data:`HEIGHTS` are published proportions, each with its
source. All points are in the normalised coronal space of
:mod:`geomark.project` (column 0 height, 0 at the feet and 1 at the top of
the head, in statures; column 1 lateral, + = subject's left).

The golden section proper (Zeising, thesis §2.3.6) puts the umbilicus at
stature / phi = 0.618 (phi = (1 + sqrt 5) / 2, the root of its eqs. 8-11)
and the joints at further golden cuts; the thesis
reports that those cuts miss real bodies (knees, arms and shoulders
elsewhere), so the joints' heights here are the measured segment proportions
of Drillis & Contini (1966), of which the golden section is the idealisation:
the elbow at 0.630 against the umbilicus' 0.618, say.

:func:`golden_markers` is the stage; :func:`leg_markers` and
:func:`arm_markers` are its steps, :func:`check_options` and
:func:`check_heights` check what it is given.
"""

from __future__ import annotations

import math
import types

import numpy as np

from ..errors import InputError
from ..markers import SIDES
from ..shape.polyline import arc_lengths, point_along, polyline_length
from . import refine
from .arms import MIN_ARM_DIRECTION_LENGTH, arm_axis, arm_path
from .labelling import Labelling
from .params import check_number
from .rules import body_parts, hip, point_at_height

#: Upper arm length, acromion to elbow, as a fraction of stature (Drillis & Contini 1966).
UPPER_ARM = 0.186

#: Height of each joint as a fraction of stature, for a person standing with
#: the arms hanging (read-only):
#:
#: * ankle 0.039: the malleoli (Drillis & Contini 1966);
#: * knee 0.285: the knee joint (Drillis & Contini 1966);
#: * hip 0.530: the greater trochanter (Drillis & Contini 1966), whose tip is
#:   level with the centre of the femoral head;
#: * wrist 0.485 and elbow 0.630 (Drillis & Contini 1966); the elbow is the
#:   golden section's umbilicus, 1 / phi = 0.618, to 12 thousandths;
#: * shoulder 0.786: the acromion at 0.818 (Drillis & Contini 1966) less 17 %
#:   of the upper arm, where the shoulder joint centre lies below it (Rab et
#:   al. 2002, the rule of geomark's truth markers);
#: * head 0.930: the tragions, on the Frankfort plane a little below the eyes
#:   at 0.936 (Drillis & Contini 1966).
HEIGHTS = types.MappingProxyType(
    {
        "head": 0.930,
        "shoulder": 0.818 - 0.17 * UPPER_ARM,
        "elbow": 0.630,
        "wrist": 0.485,
        "hip": 0.530,
        "knee": 0.285,
        "ankle": 0.039,
    }
)
#: The fingertips of a hanging arm, as a fraction of stature (Drillis & Contini 1966).
FINGERTIP_HEIGHT = 0.377
#: Where elbows and wrists are placed: ``"hand"``, their height above the
#: fingertips taken as a length along the arm from the hand's end (a hanging
#: arm's drop is its length, so an abducted arm keeps its proportions); or
#: ``"height"``, at their heights on the arm's skeleton, literally as the
#: thesis' variant places every marker.
ARM_RULES = ("hand", "height")


def golden_markers(skeleton, *, heights=None, arm_rule="hand", min_limb_length=0.03):
    """The 13 markers at their proportional heights on a body's skeleton.

    Parameters
    ----------
    skeleton : geomark.shape.SkeletonGraph
        The medial axis of the body's alpha hull, normalised.
    heights : dict of str to float, optional
        Changes to :data:`HEIGHTS` by joint name (``"knee"``, ...).
    arm_rule : {"hand", "height"}
        See :data:`ARM_RULES`.
    min_limb_length : float
        Skeleton limbs shorter than this (normalised, >= 0) are spurs.

    Returns
    -------
    Labelling
        The markers of a part that was not found are filled in
        (:func:`geomark.label.refine.fill_missing`) and flagged ``"inferred"``;
        ``parts["node_parts"]`` is empty (there are no centres).

    Raises
    ------
    InputError
        A height or rule out of its range or choices.
    """
    heights, arm_rule, min_limb_length = check_options(heights, arm_rule, min_limb_length)
    parts = body_parts(skeleton, min_length=min_limb_length)
    parts["node_parts"] = np.empty(0, dtype=object)
    found = {}
    for side in SIDES:
        joints = {}
        if f"{side}_leg" in parts:
            joints |= leg_markers(parts[f"{side}_leg"], heights)
        if f"{side}_arm" in parts:
            joints |= arm_markers(parts[f"{side}_arm"], heights, arm_rule=arm_rule)
        found |= {f"{side}_{joint}": point for joint, point in joints.items()}
    if "head" in parts:
        found["head"] = point_at_height(parts["head"], heights["head"])
    markers, flags = refine.fill_missing(found, midline=parts["midline"])
    return Labelling(markers, flags, parts)


def check_options(heights, arm_rule, min_limb_length):
    """The options of :func:`golden_markers`, checked: (heights, arm_rule, min_limb_length).

    Raises
    ------
    InputError
        One out of its range or choices (see :func:`check_heights`).

    Examples
    --------
    >>> check_options(None, "elbow", 0.03)
    Traceback (most recent call last):
    ...
    geomark.errors.InputError: expected arm_rule one of 'hand', 'height', got 'elbow'
    """
    heights = check_heights(heights)
    if not isinstance(arm_rule, str) or arm_rule not in ARM_RULES:
        raise InputError(
            f"expected arm_rule one of {', '.join(map(repr, ARM_RULES))}, got {arm_rule!r}"
        )
    min_limb_length = check_number(min_limb_length, "min_limb_length", 0, math.inf)
    return heights, arm_rule, min_limb_length


def check_heights(heights):
    """:data:`HEIGHTS` with the given changes, checked.

    Parameters
    ----------
    heights : dict of str to float or None

    Returns
    -------
    dict of str to float

    Raises
    ------
    InputError
        Not a dict, a name not in :data:`HEIGHTS`, a height outside (0, 1),
        or joints out of their order from the ankles up (the wrist above
        :data:`FINGERTIP_HEIGHT`).

    Examples
    --------
    >>> check_heights({"knee": 0.25})["knee"]
    0.25
    >>> check_heights({"knee": 0.6})
    Traceback (most recent call last):
    ...
    geomark.errors.InputError: expected heights rising ankle < knee < hip < elbow < \
shoulder < head and 0.377 (fingertips) < wrist < elbow, got {'ankle': 0.039, 'knee': 0.6, \
'hip': 0.53, 'wrist': 0.485, 'elbow': 0.63, 'shoulder': 0.786, 'head': 0.93}
    """
    if heights is None:
        heights = {}
    if not isinstance(heights, dict):
        raise InputError(f"expected heights as a dict, got {type(heights).__name__}")
    unknown = sorted(set(heights) - set(HEIGHTS), key=str)
    if unknown:
        raise InputError(f"expected heights of {list(HEIGHTS)}, got {unknown}")
    merged = dict(HEIGHTS) | {
        name: check_number(value, f"heights[{name!r}]", 0, 1, open_low=True, open_high=True)
        for name, value in heights.items()
    }
    chain = ("ankle", "knee", "hip", "elbow", "shoulder", "head")
    rising = all(merged[a] < merged[b] for a, b in zip(chain, chain[1:]))
    # the wrist above the fingertips: the hand rule measures from them
    if not rising or not FINGERTIP_HEIGHT < merged["wrist"] < merged["elbow"]:
        order = ("ankle", "knee", "hip", "wrist", "elbow", "shoulder", "head")
        shown = {name: round(merged[name], 3) for name in order}
        raise InputError(
            f"expected heights rising {' < '.join(chain)} and {FINGERTIP_HEIGHT} (fingertips) "
            f"< wrist < elbow, got {shown}"
        )
    return merged


def leg_markers(line, heights):
    """Ankle and knee of one leg at their heights on its skeleton, and its hip.

    The hip lies at its height on the straight line through ankle and knee
    (thesis §3.3.4): the leg's skeleton stops at the crotch, below the hip,
    and its last nodes turn into the torso's, so continuing it would follow
    that turn.

    Parameters
    ----------
    line : (j, 2) float
        The leg's skeleton from the foot up.
    heights : dict of str to float
        From :func:`check_heights`.

    Returns
    -------
    dict of str to (2,) float
    """
    ankle = point_at_height(line, heights["ankle"])
    knee = point_at_height(line, heights["knee"])
    # no candidates to take the hip's height from: it is the given height
    return {"ankle": ankle, "knee": knee, "hip": hip(ankle, knee, (), height=heights["hip"])}


def arm_markers(line, heights, *, arm_rule="hand"):
    """Shoulder, elbow and wrist of one arm.

    The shoulder is where the arm's straight lower part
    (:func:`~geomark.label.arms.arm_axis`), followed up past the armpit,
    reaches the shoulder's height: the axis of an arm held out passes
    through the shoulder joint.

    Parameters
    ----------
    line : (j, 2) float
        The arm's skeleton from the hand inwards (it stops at the armpit).
    heights : dict of str to float
        From :func:`check_heights`.
    arm_rule : {"hand", "height"}
        See :data:`ARM_RULES`.

    Returns
    -------
    dict of str to (2,) float
        The joints found: an arm shorter than
        :data:`~geomark.label.arms.MIN_ARM_DIRECTION_LENGTH`, or whose
        straight part does not rise towards the shoulder's height, gives no
        shoulder, and by ``"hand"`` only the joints within its length.
    """
    start, direction = arm_axis(line)
    shoulder = None
    # a stump of an arm (a hand meeting the thigh, say) shows no direction of its own
    if (
        polyline_length(line) >= MIN_ARM_DIRECTION_LENGTH
        and direction is not None
        and direction[0] > 0
        and start[0] < heights["shoulder"]
    ):
        shoulder = start + (heights["shoulder"] - start[0]) / direction[0] * direction
    if arm_rule == "height":
        found = {joint: point_at_height(line, heights[joint]) for joint in ("elbow", "wrist")}
    else:
        # the arm's skeleton stops at the armpit, below the elbow of an arm
        # held out: past it, the arm runs on straight to the shoulder
        path = line if shoulder is None else arm_path(line, shoulder)[::-1]
        arc = arc_lengths(path)
        lengths = {joint: heights[joint] - FINGERTIP_HEIGHT for joint in ("elbow", "wrist")}
        # a joint beyond the end of an arm seen only in part is left to the fill-ins
        found = {
            joint: point_along(path, arc, length)
            for joint, length in lengths.items()
            if length <= arc[-1]
        }
    return found if shoulder is None else found | {"shoulder": shoulder}
