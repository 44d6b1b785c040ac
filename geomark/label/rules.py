"""Anthropometric rules of maier2011 for the legs, the hips and the head (thesis §3.3.4).

Functions on plain arrays in the normalised coronal space of
:mod:`geomark.project` (column 0 = height, 0 at the feet and 1 at the top of
the head; column 1 = lateral, + = subject's left):

1. :func:`body_parts` names the limbs of the medial axis of the body's
   alpha hull (:meth:`geomark.shape.SkeletonGraph.limbs`) by where they end:
   the two lowest are the legs, the highest the head, the two reaching
   furthest sideways the arms; :func:`assign_nodes` gives every centre of
   the segmenter the part of its nearest skeleton node.
2. :func:`ankle`, :func:`knee`, :func:`hip` and :func:`head` apply the rules
   of thesis §3.3.4 to one part each; :func:`point_at_height` places a joint
   at an anthropometric height on a limb's skeleton and
   :func:`across_body` at a fraction of the body's width.

The arms are in :mod:`geomark.label.arms`, the fill-ins for parts that were
not seen in :mod:`geomark.label.refine`.
"""

from __future__ import annotations

import numpy as np
import shapely

from ..errors import InputError
from ..markers import SIDES, side_sign
from ..shape.polyline import extend_to_height, project_onto_polyline

#: A leg ends near the floor (feet at height 0); an arm ends at the hand, above
#: the knees and below the shoulders (thesis §3.3.4, CAESAR standing pose).
MAX_FOOT_HEIGHT = 0.15
ARM_END_HEIGHTS = (0.2, 0.85)
#: The head's end is the top of the body.
MIN_HEAD_HEIGHT = 0.8
#: Centres of the head part above this height are the head's own (below is
#: the neck and the shoulders: the chin lies at 0.87 and the acromia at 0.82
#: of stature, Drillis & Contini 1966).
MIN_HEAD_NODE_HEIGHT = 0.85
#: Hip joint centres lie this fraction of the way from the midline to the
#: side of the hips at their height: mean over 40 geomark.synth calibration
#: subjects (seed 123) with landmark truth (0.40 +- 0.05).
HIP_WIDTH_FRACTION = 0.40


def body_parts(skeleton, *, min_length):
    """Name the limbs of a body's skeleton graph.

    Parameters
    ----------
    skeleton : geomark.shape.SkeletonGraph
        The medial axis, in normalised coronal space.
    min_length : float
        Shorter limbs are spurs (:meth:`~geomark.shape.SkeletonGraph.limbs`).

    Returns
    -------
    dict
        ``"left_leg"``, ``"right_leg"``, ``"left_arm"``, ``"right_arm"``,
        ``"head"``: (j, 2) float polylines from the extremity inwards, for the
        parts that were found; ``"midline"``: lateral position of the body's
        midline (float); ``"labels"``: (k,) object array naming the part of
        every skeleton node (``"torso"`` for the rest).
    """
    nodes = skeleton.nodes
    limbs = skeleton.limbs(min_length=min_length)
    ends = np.array([nodes[limb[0]] for limb in limbs]).reshape(-1, 2)
    parts, used = {}, set()
    if len(ends) and ends[:, 0].max() >= MIN_HEAD_HEIGHT:
        top = int(np.argmax(ends[:, 0]))
        parts["head"], used = limbs[top], {top}
    if "head" in parts:
        midline = float(nodes[parts["head"][0], 1])
    else:
        midline = float(np.median(nodes[:, 1])) if len(nodes) else 0.0
    for side in SIDES:
        lateral = side_sign(side) * (ends[:, 1] - midline)
        feet = [
            i
            for i in range(len(ends))
            if i not in used and ends[i, 0] <= MAX_FOOT_HEIGHT and lateral[i] > 0
        ]
        if feet:
            foot = min(feet, key=lambda i: ends[i, 0])
            parts[f"{side}_leg"] = limbs[foot]
            used.add(foot)
        lo, hi = ARM_END_HEIGHTS
        hands = [
            i
            for i in range(len(ends))
            if i not in used and lo <= ends[i, 0] <= hi and lateral[i] > 0
        ]
        if hands:
            hand = max(hands, key=lambda i: lateral[i])
            parts[f"{side}_arm"] = limbs[hand]
            used.add(hand)
    labels = np.full(len(nodes), "torso", dtype=object)
    for name, limb in parts.items():
        labels[limb] = name
    result = {name: nodes[limb] for name, limb in parts.items()}
    result["midline"] = midline
    result["labels"] = labels
    return result


def assign_nodes(som_nodes, skeleton_nodes, labels):
    """Part of each SOM node: the part of its nearest skeleton node.

    Parameters
    ----------
    som_nodes : (p, 2) float
    skeleton_nodes : (k, 2) float
    labels : (k,) object
        From :func:`body_parts`.

    Returns
    -------
    (p,) object
    """
    som_nodes = np.asarray(som_nodes, dtype=np.float64).reshape(-1, 2)
    skeleton_nodes = np.asarray(skeleton_nodes, dtype=np.float64).reshape(-1, 2)
    if not len(som_nodes) or not len(skeleton_nodes):
        return np.full(len(som_nodes), "torso", dtype=object)
    d = np.linalg.norm(som_nodes[:, None, :] - skeleton_nodes[None, :, :], axis=2)
    return np.asarray(labels, dtype=object)[np.argmin(d, axis=1)]


def ankle(leg_nodes, leg_line):
    """Ankle: the leg's lowest SOM node, centred on the leg's skeleton.

    Thesis §3.3.4 places the ankles at the ends of the legs; the lowest node
    of the lattice on each leg is that end.

    Parameters
    ----------
    leg_nodes : (p, 2) float
        SOM nodes on this leg (may be empty).
    leg_line : (j, 2) float
        The leg's skeleton polyline, from the foot upwards.

    Returns
    -------
    (2,) float, or None when the leg has no SOM node
    """
    leg_nodes = np.asarray(leg_nodes, dtype=np.float64).reshape(-1, 2)
    if not len(leg_nodes):
        return None
    return project_onto_polyline(leg_nodes[np.argmin(leg_nodes[:, 0])], leg_line)


def knee(candidates, leg_line, *, height=0.25):
    """Knee: mean of the two candidate nodes nearest ``height`` on the leg.

    Thesis §3.3.4 searches for the knee near 0.25 of the normalised height
    and averages the two nearest nodes; the result is centred on the leg's
    skeleton.

    Parameters
    ----------
    candidates : (p, 2) float
        Nodes on this leg (skeleton or SOM nodes).
    leg_line : (j, 2) float
        The leg's skeleton polyline.
    height : float
        Normalised knee height to search at.

    Returns
    -------
    (2,) float, or None without candidates
    """
    return point_at_height(leg_line, height, candidates=candidates)


def point_at_height(line, height, *, candidates=None):
    """A point of a skeleton polyline at a given height.

    Parameters
    ----------
    line : (j, 2) float
        The polyline (a limb's skeleton).
    height : float
        Normalised height.
    candidates : (p, 2) float, optional
        Nodes to search; the line's own nodes by default.

    Returns
    -------
    (2,) float, or None without candidates
        The mean of the two candidates nearest ``height``, centred on the
        line (its nearest point there). A line that stops below ``height``
        (a leg whose thigh touches the other in the coronal plane, so its
        skeleton joins the torso's low) is first continued straight on.
    """
    line = extend_to_height(line, height)
    point = nearest_height_mean(line if candidates is None else candidates, height)
    return None if point is None else project_onto_polyline(point, line)


def hip(ankle_point, knee_point, candidates, *, height=0.45):
    """Hip joint centre from the ankle-knee line (thesis §3.3.4).

    The hip's height is the mean height of the two candidate nodes nearest
    ``height``; its lateral position is where the straight line through the
    ankle and the knee reaches that height (above the crotch the leg's own
    skeleton has merged into the torso's, so it is extrapolated).

    Parameters
    ----------
    ankle_point, knee_point : (2,) float
    candidates : (p, 2) float
        Nodes to take the hip height from.
    height : float
        Normalised hip height to search at.

    Returns
    -------
    (2,) float
    """
    ankle_point = np.asarray(ankle_point, dtype=np.float64)
    knee_point = np.asarray(knee_point, dtype=np.float64)
    found = nearest_height_mean(candidates, height)
    hip_height = height if found is None else float(found[0])
    rise = knee_point[0] - ankle_point[0]
    slope = (knee_point[1] - ankle_point[1]) / rise if abs(rise) > 1e-9 else 0.0
    return np.array([hip_height, knee_point[1] + slope * (hip_height - knee_point[0])])


def across_body(hull, height, midline, side, *, fraction, step=0.001):
    """A point a given fraction of the way from the midline to the body's side.

    Going out from the midline at ``height`` to the edge of the silhouette
    on one side, the point ``fraction`` of the way. Hip joint centres
    (:data:`HIP_WIDTH_FRACTION`) and shoulders
    (:data:`geomark.label.arms.SHOULDER_WIDTH_FRACTION`) sit at stable
    fractions of the body's half-width at their heights.

    Parameters
    ----------
    hull : shapely Polygon or MultiPolygon
        The alpha hull (with its holes filled).
    height : float
        Normalised height.
    midline : float
        Lateral position of the body's midline.
    side : {"left", "right"}
    fraction : float
        Where the point lies between the midline (0) and the edge (1).
    step : float
        Sampling step along the way out.

    Returns
    -------
    (2,) float, or None when the midline at that height is outside the hull
    """
    sign = side_sign(side)
    if not sign:
        raise InputError(f"expected side 'left' or 'right', got {side!r}")
    t = np.arange(0.0, 0.5, step)
    inside = shapely.contains_xy(hull, np.full(len(t), height), midline + sign * t)
    if not inside[0]:
        return None
    edge = t[np.argmin(inside)] if not inside.all() else t[-1]
    return np.array([height, midline + sign * fraction * edge])


def head(som_nodes, head_line, *, n_nodes=2, vertex_offset=None):
    """Head: mean of the two highest SOM nodes, projected onto the skeleton.

    Parameters
    ----------
    som_nodes : (p, 2) float
        All pruned SOM nodes.
    head_line : (j, 2) float
        The head's skeleton polyline from the top down.
    n_nodes : int
        How many of the highest nodes to average (thesis §3.3.4: two).
    vertex_offset : float, optional
        Instead of the SOM nodes, take the point of the head line this far
        below the vertex (normalised height 1): the tragions lie about 0.07
        of stature below the vertex (head height ~0.13 of stature, Drillis &
        Contini 1966), and the highest two of 22 nodes often straddle the
        neck.

    Returns
    -------
    (2,) float, or None without nodes
    """
    head_line = np.asarray(head_line, dtype=np.float64).reshape(-1, 2)
    if vertex_offset is not None and len(head_line):
        # the vertex is the top of the body: height 1 in the normalised space,
        # whereas a medial axis stops short of it
        return point_at_height(head_line, 1.0 - vertex_offset)
    som_nodes = np.asarray(som_nodes, dtype=np.float64).reshape(-1, 2)
    if not len(som_nodes):
        return None
    top = som_nodes[np.argsort(-som_nodes[:, 0])[:n_nodes]].mean(axis=0)
    return project_onto_polyline(top, head_line)


def nearest_height_mean(candidates, height, *, count=2):
    """Mean of the ``count`` candidates whose height is nearest ``height``."""
    candidates = np.asarray(candidates, dtype=np.float64).reshape(-1, 2)
    if not len(candidates):
        return None
    order = np.argsort(np.abs(candidates[:, 0] - height), kind="stable")
    return candidates[order[:count]].mean(axis=0)
