"""Anthropometric labelling and refinement of maier2011 (thesis §3.3.4).

:func:`label_markers` turns the pruned SOM nodes and the medial axis of a
body's alpha hull - both in the normalised coronal space of
:mod:`geomark.project` - into the 13 markers, in 2-D, with flags. The rules
themselves are in :mod:`geomark.label.rules`, the fill-ins for unseen parts
in :mod:`geomark.label.refine`.
"""

from __future__ import annotations

import numpy as np
import shapely

from ..errors import InputError
from . import refine, rules

__all__ = ["label_markers", "refine", "rules"]


def label_markers(
    som_nodes,
    skeleton_nodes,
    skeleton_edges,
    *,
    knee_height=0.25,
    hip_height=0.45,
    ankle_height=0.039,
    leg_candidates="skeleton",
    hip_rule="ankle_knee",
    arm_rule="proportions",
    arm_extension=rules.ARM_EXTENSION,
    head_offset=0.07,
    hull=None,
    shoulder_rule="axis",
    min_limb_length=rules.MIN_LIMB_LENGTH,
):
    """Label the 13 markers of a body in the normalised coronal plane.

    Parameters
    ----------
    som_nodes : (p, 2) float
        SOM nodes kept after pruning (inside the alpha hull).
    skeleton_nodes : (k, 2) float
        Nodes of the hull's medial axis.
    skeleton_edges : (m, 2) int
        Its edges.
    knee_height, hip_height : float
        Normalised heights the knee and hip are searched at (thesis §3.3.4:
        0.25 and 0.45).
    ankle_height : float or None
        Ankles on the leg's skeleton at this normalised height (the lateral
        malleolus lies at 0.039 of stature, Drillis & Contini 1966); None for
        the thesis' lowest SOM node of each leg.
    leg_candidates : {"skeleton", "som"}
        Nodes averaged for the knee and hip: the leg's skeleton nodes (dense,
        so the searched height is met closely) or, literally as in the
        thesis, the SOM nodes on the leg (two or three per leg).
    hip_rule : {"ankle_knee", "width"}
        The hips' lateral position: on the ankle-knee line (thesis §3.3.4)
        or from the body's width at hip height
        (:func:`geomark.label.rules.across_body`; needs ``hull``).
    arm_rule : {"proportions", "som"}
        Elbows and wrists at the segment proportions along the line from the
        shoulder to the hand's tip (:func:`geomark.label.refine.arm_by_proportions`),
        or, as in the thesis, from the three SOM nodes of the arm.
    arm_extension : float
        See :func:`geomark.label.rules.arm_joints`.
    head_offset : float or None
        Head from the vertex (see :func:`geomark.label.rules.head`); None
        for the thesis' two highest SOM nodes.
    hull : shapely Polygon or MultiPolygon, optional
        The alpha hull with its holes filled, needed by the hull-based rules
        (without it the shoulders come from the arm's SOM nodes).
    shoulder_rule : {"axis", "width", "som"}
        Shoulders where the arm's axis, followed up, leaves the top of the
        shoulder (:func:`geomark.label.rules.shoulder_from_hull`; the width
        rule where no arm shows a straight forearm), at a fraction of the
        shoulders' width (:func:`geomark.label.rules.across_body`), or, as in
        the thesis, at the arm's top SOM node.
    min_limb_length : float
        See :func:`geomark.label.rules.skeleton_limbs`.

    Returns
    -------
    markers : dict of str to (2,) float
        All 13 markers (normalised height, lateral).
    flags : dict of str to list of str
        ``"inferred"`` for markers placed by a fill-in.
    parts : dict
        The body parts of :func:`geomark.label.rules.body_parts` plus
        ``"node_parts"``, the part of every SOM node.
    """
    if leg_candidates not in ("skeleton", "som"):
        raise InputError(f"expected leg_candidates 'skeleton' or 'som', got {leg_candidates!r}")
    if hip_rule not in ("ankle_knee", "width"):
        raise InputError(f"expected hip_rule 'ankle_knee' or 'width', got {hip_rule!r}")
    if shoulder_rule not in ("axis", "width", "som"):
        raise InputError(f"expected shoulder_rule 'axis', 'width' or 'som', got {shoulder_rule!r}")
    if arm_rule not in ("proportions", "som"):
        raise InputError(f"expected arm_rule 'proportions' or 'som', got {arm_rule!r}")
    som_nodes = np.asarray(som_nodes, dtype=np.float64).reshape(-1, 2)
    skeleton_nodes = np.asarray(skeleton_nodes, dtype=np.float64).reshape(-1, 2)
    parts = rules.body_parts(skeleton_nodes, skeleton_edges, min_length=min_limb_length)
    node_parts = rules.assign_nodes(som_nodes, skeleton_nodes, parts["labels"])
    parts["node_parts"] = node_parts
    found = {}
    for side in ("left", "right"):
        leg = parts.get(f"{side}_leg")
        if leg is None:
            continue
        leg_nodes = som_nodes[node_parts == f"{side}_leg"]
        # the hips lie above the crotch, where the legs have joined the torso
        hip_candidates = skeleton_nodes if leg_candidates == "skeleton" else som_nodes
        if ankle_height is None:
            found[f"{side}_ankle"] = rules.ankle(leg_nodes, leg)
        else:
            found[f"{side}_ankle"] = rules.point_at_height(leg, ankle_height)
        if leg_candidates == "skeleton":
            # the leg's own (continued) skeleton: thighs that touch in the
            # coronal plane join the torso below the knees
            found[f"{side}_knee"] = rules.point_at_height(leg, knee_height)
        else:
            found[f"{side}_knee"] = rules.knee(leg_nodes, leg, height=knee_height)
        if found[f"{side}_ankle"] is not None and found[f"{side}_knee"] is not None:
            found[f"{side}_hip"] = rules.hip(
                found[f"{side}_ankle"], found[f"{side}_knee"], hip_candidates, height=hip_height
            )
        if hip_rule == "width" and hull is not None and f"{side}_hip" in found:
            sign = 1.0 if side == "left" else -1.0
            height = found[f"{side}_hip"][0]
            by_width = rules.across_body(
                hull, height, parts["midline"], sign, fraction=rules.HIP_WIDTH_FRACTION
            )
            if by_width is not None:
                found[f"{side}_hip"] = by_width
    shoulder_hull = None if shoulder_rule == "som" else hull
    found |= _arms(
        som_nodes,
        parts,
        shoulder_hull,
        shoulder_rule=shoulder_rule,
        arm_rule=arm_rule,
        arm_extension=arm_extension,
    )
    if "head" in parts:
        found["head"] = rules.head(som_nodes, parts["head"], vertex_offset=head_offset)
    markers, flags = refine.fill_missing(found, midline=parts["midline"])
    return markers, flags, parts


#: Highest a shoulder joint found along the arm's axis may lie (normalised
#: height): the acromion is at ~0.82 of stature; higher is the neck or head.
MAX_SHOULDER_HEIGHT = 0.86

#: Largest height difference (normalised) accepted between a shoulder found by
#: climbing a mirrored arm axis and the other, measured shoulder: ~35 mm.
MAX_SHOULDER_DROP = 0.02


def _arms(som_nodes, parts, hull, *, shoulder_rule, arm_rule, arm_extension):
    """Shoulders, elbows and wrists of the arms that were found."""
    lines = {side: parts[f"{side}_arm"] for side in ("left", "right") if f"{side}_arm" in parts}
    axes = {side: rules.arm_axis(line) for side, line in lines.items()}
    # an arm whose skeleton runs from the hand well up the forearm shows its
    # own direction
    straight = {
        side
        for side, line in lines.items()
        if rules.polyline_length(line) >= rules.MIN_ARM_DIRECTION_LENGTH
        and axes[side][1] is not None
    }
    shoulders = {}
    if hull is not None and (shoulder_rule == "width" or not straight):
        for side, sign in (("left", 1.0), ("right", -1.0)):
            point = rules.across_body(
                hull,
                rules.SHOULDER_HEIGHT,
                parts["midline"],
                sign,
                fraction=rules.SHOULDER_WIDTH_FRACTION,
            )
            if point is not None:
                shoulders[side] = point
    elif hull is not None:
        for side in straight:
            shoulders[side] = rules.shoulder_from_hull(*axes[side], hull)
            if shoulders[side] is None or shoulders[side][0] > MAX_SHOULDER_HEIGHT:
                # a steep arm axis on broad, muscular shoulders runs on through
                # the neck and leaves the silhouette at the head: take the
                # shoulder from the body's width instead
                sign = 1.0 if side == "left" else -1.0
                shoulders[side] = rules.across_body(
                    hull,
                    rules.SHOULDER_HEIGHT,
                    parts["midline"],
                    sign,
                    fraction=rules.SHOULDER_WIDTH_FRACTION,
                )
        shoulders = {side: point for side, point in shoulders.items() if point is not None}
        for side, other in (("left", "right"), ("right", "left")):
            # a stump, an arm that meets the torso low, or no arm at all: the
            # shoulders are symmetric, so climb the other arm's axis, mirrored,
            # from below the mirrored shoulder, to this side's shoulder top
            if side not in straight:
                direction = axes[other][1] * [1.0, -1.0]
                mirrored = refine.mirror(shoulders[other], parts["midline"])
                start = mirrored - 0.1 * direction
                climbed = (
                    rules.shoulder_from_hull(start, direction, hull)
                    if shapely.contains_xy(hull, *start)
                    else None
                )
                # when the gap under this arm is closed the climb can start
                # outside the body or stop well below the shoulder; the
                # mirrored shoulder is then the better guess (shoulders are
                # level in CAESAR pose)
                too_low = climbed is None or climbed[0] < mirrored[0] - MAX_SHOULDER_DROP
                shoulders[side] = mirrored if too_low else climbed
    found = {f"{side}_shoulder": point for side, point in shoulders.items()}
    reaches = {
        side: rules.polyline_length(rules.arm_path(lines[side], shoulders[side]))
        if side in shoulders
        else rules.polyline_length(rules.extend_polyline(lines[side], arm_extension))
        for side in lines
    }
    for side, other in (("left", "right"), ("right", "left")):
        if side not in lines:
            continue
        visible = refine.visible_arm_joints(reaches[side], reaches.get(other))
        shoulder = shoulders.get(side)
        if arm_rule == "proportions" and shoulder is not None:
            full = reaches[side]
            if "wrist" not in visible and other in reaches:
                full = reaches[other]
            path = rules.arm_path(lines[side], shoulder)
            joints = refine.arm_by_proportions(path, full, joints=visible)
        else:
            joints = rules.arm_joints(
                som_nodes, lines[side], joints=visible, extension=arm_extension
            )
            if shoulder is not None:
                joints["shoulder"] = shoulder
        found |= {f"{side}_{joint}": point for joint, point in joints.items()}
    return found
