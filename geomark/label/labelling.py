"""The labelling stage: 13 markers in the coronal plane from the skeleton and the centres."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..markers import MARKER_NAMES, SIDES, side_sign
from . import refine
from . import rules as anatomy
from .arms import place_arms
from .params import as_rules


@dataclasses.dataclass(frozen=True)
class Labelling:
    """The markers of one body in the normalised coronal plane.

    Attributes
    ----------
    markers : dict of str to (2,) float
        All 13 markers (normalised height, lateral).
    flags : dict of str to list of str
        ``"inferred"`` for markers placed by a fill-in.
    parts : dict
        The body parts of :func:`geomark.label.anatomy.body_parts` plus
        ``"node_parts"``, the part of every centre.
    """

    markers: dict
    flags: dict
    parts: dict

    def to_array(self):
        """(13, 2) float : the markers in :data:`~geomark.markers.MARKER_NAMES` order."""
        return np.array([self.markers[name] for name in MARKER_NAMES])


def label_markers(centres, skeleton, rules=None, *, hull=None):
    """Label the 13 markers of a body in the normalised coronal plane.

    Parameters
    ----------
    centres : (p, 2) float
        The segmenter's centres kept after pruning (inside the alpha hull):
        SOM nodes, k-means centres, ...
    skeleton : geomark.shape.SkeletonGraph
        The medial axis of the hull.
    rules : LabelRules or str, optional
        The rules or a preset's name; geomark's
        (:data:`~geomark.label.GEOMARK_RULES`) by default.
    hull : shapely Polygon or MultiPolygon, optional
        The alpha hull with its holes filled (rays to the top of the shoulder
        and the side of the hip must not stop at a closed-off gap between arm
        and torso), needed by the hull-based rules; without it hips come from
        the ankle-knee line and shoulders from the arm's centres.

    Returns
    -------
    Labelling
    """
    rules = as_rules(rules)
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    parts = anatomy.body_parts(skeleton, min_length=rules.min_limb_length)
    node_parts = anatomy.assign_nodes(centres, skeleton.nodes, parts["labels"])
    parts["node_parts"] = node_parts
    found = {}
    for side in SIDES:
        if f"{side}_leg" in parts:
            leg_centres = centres[node_parts == f"{side}_leg"]
            # the hip's side of the body below the arms (thesis: the nodes
            # nearest the hip line, for each hip)
            lateral = side_sign(side) * (centres[:, 1] - parts["midline"])
            body = np.isin(node_parts, [f"{side}_leg", "torso"]) & (lateral > 0)
            found |= _leg(side, parts, leg_centres, centres[body], skeleton, rules, hull)
    found |= place_arms(centres, parts, None if rules.shoulder_rule == "som" else hull, rules)
    if "head" in parts:
        # the head's own nodes when the head holds any (thesis: one, or two
        # averaged), else the highest of all
        head_centres = centres[
            (node_parts == "head") & (centres[:, 0] >= anatomy.MIN_HEAD_NODE_HEIGHT)
        ]
        found["head"] = anatomy.head(
            head_centres if len(head_centres) else centres,
            parts["head"],
            vertex_offset=rules.head_offset,
        )
    markers, flags = refine.fill_missing(found, midline=parts["midline"])
    return Labelling(markers, flags, parts)


def _leg(side, parts, leg_centres, side_centres, skeleton, rules, hull):
    """Ankle, knee and hip of one leg that was found."""
    leg = parts[f"{side}_leg"]
    if rules.ankle_height is None:
        ankle = anatomy.ankle(leg_centres, leg)
    else:
        ankle = anatomy.point_at_height(leg, rules.ankle_height)
    if rules.leg_candidates == "skeleton":
        # the leg's own (continued) skeleton: thighs that touch in the
        # coronal plane join the torso below the knees
        knee = anatomy.point_at_height(leg, rules.knee_height)
    else:
        # the nodes of this side of the body, not only those nearest the
        # leg's skeleton: where the thighs touch, the leg's skeleton stops
        # below the knee and the nodes around the knee are the torso's
        knee = anatomy.knee(side_centres, leg, height=rules.knee_height)
    found = {f"{side}_ankle": ankle, f"{side}_knee": knee}
    if ankle is None or knee is None:
        return found
    # the hips lie above the crotch, where the legs have joined the torso
    candidates = skeleton.nodes if rules.leg_candidates == "skeleton" else side_centres
    hip = anatomy.hip(ankle, knee, candidates, height=rules.hip_height)
    if rules.hip_rule == "width" and hull is not None:
        by_width = anatomy.across_body(
            hull, hip[0], parts["midline"], side, fraction=anatomy.HIP_WIDTH_FRACTION
        )
        hip = hip if by_width is None else by_width
    return found | {f"{side}_hip": hip}
