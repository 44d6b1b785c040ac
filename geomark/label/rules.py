"""Anthropometric labelling rules of maier2011 (thesis §3.3.4).

Functions on plain arrays in the normalised coronal space of
:mod:`geomark.project` (column 0 = height, 0 at the feet and 1 at the top of
the head; column 1 = lateral, + = subject's left). They turn the medial axis
of the body's alpha hull into body parts and the pruned SOM nodes into
markers:

1. :func:`body_parts` splits the skeleton graph into limbs (branches from an
   extremity to the first junction) and names them by where they end: the
   two lowest are the legs, the highest the head, the two reaching furthest
   sideways the arms.
2. :func:`ankle`, :func:`knee`, :func:`hip`, :func:`arm_joints` and
   :func:`head` apply the rules of thesis §3.3.4 to one part each;
   :func:`arm_axis` and :func:`shoulder_from_hull` are geomark's refinement
   of the shoulders (the arm's axis followed up to the top of the shoulder),
   and :func:`point_at_height` places a joint at an anthropometric height on
   a limb's skeleton.

Fill-ins for parts that were not seen live in :mod:`geomark.label.refine`.
"""

from __future__ import annotations

import numpy as np
import shapely

#: Limbs shorter than this (normalised units) are spurs of the medial axis from
#: boundary noise, not body parts. A forearm stump is longer.
MIN_LIMB_LENGTH = 0.03
#: A leg ends near the floor (feet at height 0); an arm ends at the hand, above
#: the knees and below the shoulders (thesis §3.3.4, CAESAR standing pose).
MAX_FOOT_HEIGHT = 0.15
ARM_END_HEIGHTS = (0.2, 0.85)
#: The head's end is the top of the body.
MIN_HEAD_HEIGHT = 0.8
#: How far above the armpit junction the arm line is extended to reach the
#: shoulder joint, and how close to that line a SOM node must be to count as
#: an arm node (normalised units; the arm is about 0.06 wide).
ARM_EXTENSION = 0.12
ARM_NODE_DISTANCE = 0.05
#: Hip joint centres lie this fraction of the way from the midline to the
#: side of the hips at their height, and shoulder markers this fraction of
#: the way to the side of the shoulders at :data:`SHOULDER_HEIGHT`: means over
#: 40 geomark.synth calibration subjects (seed 123) with landmark truth (hips
#: 0.40 +- 0.05, shoulders 0.80 +- 0.035 at height 0.807 +- 0.009; the
#: acromion is the shoulder's lateral corner, under a few cm of deltoid).
HIP_WIDTH_FRACTION = 0.40
SHOULDER_WIDTH_FRACTION = 0.80
SHOULDER_HEIGHT = 0.805
#: Distance of the shoulder joint below the top of the shoulder, along the
#: arm's line (normalised units; see :func:`shoulder_from_hull`).
SHOULDER_DEPTH = 0.04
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
#: The joints of an arm, from the shoulder down (thesis §3.3.4: three nodes).
ARM_JOINTS = ("shoulder", "elbow", "wrist")


def skeleton_limbs(nodes, edges, *, min_length=MIN_LIMB_LENGTH):
    """Paths from each extremity of a skeleton graph to its first junction.

    Parameters
    ----------
    nodes : (k, 2) float
        Skeleton node positions.
    edges : (m, 2) int
        Skeleton edges as node index pairs.
    min_length : float
        Limbs shorter than this are spurs: they are dropped and the graph is
        re-examined without them (so a spur does not cut a real limb short).

    Returns
    -------
    list of (j,) int
        Node indices of each limb, from the extremity (degree 1) inwards, not
        including the junction it ends at.
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    alive = np.ones(len(nodes), dtype=bool)
    while True:
        adjacency = _adjacency(len(nodes), edges[alive[edges].all(axis=1)])
        limbs = [
            _walk(adjacency, start) for start in np.flatnonzero(alive) if len(adjacency[start]) == 1
        ]
        spurs = [limb for limb in limbs if polyline_length(nodes[limb[0]]) < min_length and limb[1]]
        if not spurs:
            # short paths that end nowhere are specks (outliers), not limbs
            return [path for path, _ in limbs if polyline_length(nodes[path]) >= min_length]
        for path, _ in spurs:
            alive[path] = False


def body_parts(nodes, edges, *, min_length=MIN_LIMB_LENGTH):
    """Name the limbs of a body's skeleton graph.

    Parameters
    ----------
    nodes : (k, 2) float
        Skeleton nodes in normalised coronal space.
    edges : (m, 2) int
        Skeleton edges.
    min_length : float
        See :func:`skeleton_limbs`.

    Returns
    -------
    dict
        ``"left_leg"``, ``"right_leg"``, ``"left_arm"``, ``"right_arm"``,
        ``"head"``: (j, 2) float polylines from the extremity inwards, for the
        parts that were found; ``"midline"``: lateral position of the body's
        midline (float); ``"labels"``: (k,) object array naming the part of
        every skeleton node (``"torso"`` for the rest).
    """
    nodes = np.asarray(nodes, dtype=np.float64)
    limbs = skeleton_limbs(nodes, edges, min_length=min_length)
    ends = np.array([nodes[limb[0]] for limb in limbs]).reshape(-1, 2)
    parts, used = {}, set()
    if len(ends) and ends[:, 0].max() >= MIN_HEAD_HEIGHT:
        top = int(np.argmax(ends[:, 0]))
        parts["head"], used = limbs[top], {top}
    if "head" in parts:
        midline = float(nodes[parts["head"][0], 1])
    else:
        midline = float(np.median(nodes[:, 1])) if len(nodes) else 0.0
    for side, sign in (("left", 1.0), ("right", -1.0)):
        lateral = sign * (ends[:, 1] - midline)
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
    line = _reaching(np.asarray(line, dtype=np.float64).reshape(-1, 2), height)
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
    (:data:`HIP_WIDTH_FRACTION`) and shoulders (:data:`SHOULDER_WIDTH_FRACTION`)
    sit at stable fractions of the body's half-width at their heights.

    Parameters
    ----------
    hull : shapely Polygon or MultiPolygon
        The alpha hull (with its holes filled).
    height : float
        Normalised height.
    midline : float
        Lateral position of the body's midline.
    side : {1, -1}
        +1 for the subject's left, -1 for the right.
    fraction : float
        Where the point lies between the midline (0) and the edge (1).
    step : float
        Sampling step along the way out.

    Returns
    -------
    (2,) float, or None when the midline at that height is outside the hull
    """
    t = np.arange(0.0, 0.5, step)
    inside = shapely.contains_xy(hull, np.full(len(t), height), midline + side * t)
    if not inside[0]:
        return None
    edge = t[np.argmin(inside)] if not inside.all() else t[-1]
    return np.array([height, midline + side * fraction * edge])


def arm_joints(
    som_nodes,
    arm_line,
    *,
    joints=ARM_JOINTS,
    extension=ARM_EXTENSION,
    max_distance=ARM_NODE_DISTANCE,
):
    """Shoulder, elbow and wrist from the three SOM nodes of one arm.

    Thesis §3.3.4 labels three lattice nodes per arm - from the shoulder down,
    shoulder, elbow and wrist - and centres them on the skeleton. The arm's
    skeleton stops at the armpit, where the arm meets the torso in the
    coronal plane, so it is extended inwards along the arm's direction by
    ``extension`` to reach the shoulder.

    Parameters
    ----------
    som_nodes : (p, 2) float
        All pruned SOM nodes.
    arm_line : (j, 2) float
        The arm's skeleton polyline from the hand inwards.
    joints : tuple of str
        The joints the arm shows, top first: as many nodes are taken (a
        truncated arm shows fewer; see
        :func:`geomark.label.refine.visible_arm_joints`).
    extension : float
        Length added to the arm line beyond the armpit.
    max_distance : float
        SOM nodes further than this from the extended arm line are not arm
        nodes.

    Returns
    -------
    dict of str to (2,) float
        The joints found. With fewer nearby nodes than joints, the top node
        is the shoulder and the lowest the last joint asked for.
    """
    som_nodes = np.asarray(som_nodes, dtype=np.float64).reshape(-1, 2)
    line = extend_polyline(arm_line, extension)
    if not len(som_nodes) or not len(line):
        return {}
    along, dist, feet = polyline_coordinates(som_nodes, line)
    near = np.flatnonzero(dist <= max_distance)
    # the nodes furthest up the arm line (furthest from the hand), top first
    chosen = near[np.argsort(-along[near])][: len(joints)]
    names = joints if len(chosen) == len(joints) else (joints[0], joints[-1])[: len(chosen)]
    return {name: feet[index] for name, index in zip(names, chosen)}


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
    steps = np.linalg.norm(np.diff(arm_line, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    target = min(length, arc[-1])
    start = np.array([np.interp(target, arc, arm_line[:, k]) for k in range(2)])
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
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(arm_line, axis=0), axis=1))])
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
    start = np.asarray(start, dtype=np.float64)
    direction = np.asarray(direction, dtype=np.float64)
    t = np.arange(step, max_length, step)
    ray = start + t[:, None] * direction
    exits = np.flatnonzero(~shapely.contains_xy(hull, ray[:, 0], ray[:, 1]))
    length = t[exits[0]] if len(exits) else max_length
    return start + max(length - depth, 0.0) * direction


def nearest_height_mean(candidates, height, *, count=2):
    """Mean of the ``count`` candidates whose height is nearest ``height``."""
    candidates = np.asarray(candidates, dtype=np.float64).reshape(-1, 2)
    if not len(candidates):
        return None
    order = np.argsort(np.abs(candidates[:, 0] - height), kind="stable")
    return candidates[order[:count]].mean(axis=0)


def project_onto_polyline(point, line):
    """Nearest point to ``point`` (2,) on the polyline ``line`` (j, 2)."""
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    point = np.asarray(point, dtype=np.float64)
    if not len(line):
        return point
    return polyline_coordinates(point[None], line)[2][0]


def polyline_coordinates(points, line):
    """Position of points relative to a polyline.

    Parameters
    ----------
    points : (p, 2) float
    line : (j, 2) float
        Polyline vertices, j >= 1.

    Returns
    -------
    along : (p,) float
        Arc length of each point's foot from the polyline's first vertex.
    distance : (p,) float
        Distance of each point to the polyline.
    feet : (p, 2) float
        Nearest point on the polyline.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    if len(line) == 1:
        return (
            np.zeros(len(points)),
            np.linalg.norm(points - line[0], axis=1),
            np.repeat(line, len(points), 0),
        )
    a, b = line[:-1], line[1:]
    seg = b - a
    seg_len2 = np.maximum((seg**2).sum(axis=1), 1e-300)
    t = np.clip(((points[:, None, :] - a) * seg).sum(axis=2) / seg_len2, 0.0, 1.0)
    feet = a + t[..., None] * seg
    dist = np.linalg.norm(points[:, None, :] - feet, axis=2)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    start = np.concatenate([[0.0], np.cumsum(np.sqrt(seg_len2))])[:-1]
    along = start[best] + t[rows, best] * np.sqrt(seg_len2[best])
    return along, dist[rows, best], feet[rows, best]


def extend_polyline(line, length):
    """The polyline with a straight piece of ``length`` added past its end.

    The piece follows :func:`polyline_direction`.
    """
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    direction = polyline_direction(line)
    if direction is None or length <= 0:
        return line
    return np.vstack([line, line[-1] + direction * length])


def polyline_direction(line):
    """Unit direction of the polyline's last half, or None when it has none.

    The last half only: a straight-line fit would be bent by the hand at the
    other end of an arm.
    """
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    if len(line) < 2:
        return None
    direction = line[-1] - line[len(line) // 2]
    norm = np.linalg.norm(direction)
    return direction / norm if norm > 0 else None


def _reaching(line, height, *, step=0.005):
    """``line`` continued straight on, in steps, until it reaches ``height``."""
    direction = polyline_direction(line)
    if direction is None or direction[0] <= 0.5 or line[-1, 0] >= height:
        return line
    count = int(np.ceil((height - line[-1, 0]) / (direction[0] * step)))
    return np.vstack([line, line[-1] + np.outer(np.arange(1, count + 1) * step, direction)])


def _adjacency(n, edges):
    adjacency = [[] for _ in range(n)]
    for a, b in edges.tolist():
        if a != b:
            adjacency[a].append(b)
            adjacency[b].append(a)
    return adjacency


def _walk(adjacency, start):
    """(path, ends_at_junction): follow degree-2 nodes from an extremity."""
    path, previous, current = [start], -1, start
    while True:
        following = [n for n in adjacency[current] if n != previous]
        if len(following) != 1:
            return np.array(path), False
        previous, current = current, following[0]
        if len(adjacency[current]) > 2:
            return np.array(path), True
        path.append(current)
        if len(adjacency[current]) == 1:
            return np.array(path), False


def polyline_length(line):
    """Total length of the polyline ``line`` (j, 2)."""
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum()) if len(line) > 1 else 0.0
