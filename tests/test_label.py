"""Anthropometric labelling rules and fill-ins (geomark.label)."""

import dataclasses

import numpy as np
import pytest
import shapely

from geomark.errors import InputError
from geomark.label import (
    GEOMARK_RULES,
    PRESETS,
    THESIS_RULES,
    LabelRules,
    arms,
    as_rules,
    label_markers,
    refine,
    rules,
)
from geomark.markers import FLAG_INFERRED, MARKER_NAMES
from geomark.shape import SkeletonGraph
from geomark.shape.polyline import polyline_length


def _chain(start, end, step=0.005):
    n = max(2, int(np.ceil(np.linalg.norm(np.subtract(end, start)) / step)) + 1)
    return np.linspace(start, end, n)


def _graph(chains, joins):
    """Nodes/edges of polylines; ``joins`` = ((chain, index), (chain, index)) extra edges."""
    nodes, edges, offsets = [], [], []
    for chain in chains:
        offsets.append(sum(len(c) for c in nodes))
        nodes.append(chain)
        edges += [(offsets[-1] + i, offsets[-1] + i + 1) for i in range(len(chain) - 1)]
    for (ca, ia), (cb, ib) in joins:
        ia = ia % len(chains[ca])
        ib = ib % len(chains[cb])
        edges.append((offsets[ca] + ia, offsets[cb] + ib))
    return SkeletonGraph(np.concatenate(nodes), np.array(edges))


def stick_figure():
    """Skeleton of a stick figure (height 0..1): torso, head, legs apart, arms out."""
    torso = _chain((0.3, 0.0), (0.85, 0.0))  # crotch to neck, upwards
    head = _chain((1.0, 0.0), (0.86, 0.0))  # top down
    legs = {s: _chain((0.0, s * 0.09), (0.295, s * 0.05)) for s in (1, -1)}
    arms = {s: _chain((0.4, s * 0.28), (0.62, s * 0.18)) for s in (1, -1)}
    chains = [torso, head, legs[1], legs[-1], arms[1], arms[-1]]
    armpit = int(np.argmin(np.abs(torso[:, 0] - 0.62)))
    joins = [
        ((1, -1), (0, -1)),
        ((2, -1), (0, 0)),
        ((3, -1), (0, 0)),
        ((4, -1), (0, armpit)),
        ((5, -1), (0, armpit)),
    ]
    return _graph(chains, joins)


def test_body_parts_names_every_limb_of_a_stick_figure():
    graph = stick_figure()
    nodes = graph.nodes
    parts = rules.body_parts(graph, min_length=GEOMARK_RULES.min_limb_length)
    assert parts["head"][0].tolist() == [1.0, 0.0]
    assert parts["left_leg"][0].tolist() == [0.0, 0.09]
    assert parts["right_leg"][0].tolist() == [0.0, -0.09]
    assert parts["left_arm"][0].tolist() == [0.4, 0.28]
    assert parts["right_arm"][0].tolist() == [0.4, -0.28]
    assert parts["midline"] == 0.0
    # the head's limb runs down the neck and torso to the armpits' junction
    assert parts["head"][-1, 0] == pytest.approx(0.625, abs=0.006)
    torso = (nodes[:, 1] == 0) & (nodes[:, 0] >= 0.3) & (nodes[:, 0] < 0.62)
    assert (parts["labels"] == "torso").sum() == torso.sum() + 1  # + the junction


def test_leg_rules_on_a_straight_leg():
    leg = _chain((0.0, 0.1), (0.4, 0.02))  # lateral = 0.1 - 0.2 * height
    nodes = np.array([[0.05, 0.09], [0.2, 0.06], [0.3, 0.04]])
    ankle = rules.ankle(nodes, leg)
    np.testing.assert_allclose(ankle, [0.05, 0.09], atol=1e-3)
    # the two nodes nearest 0.25 (heights 0.2 and 0.3) averaged: height 0.25
    knee = rules.knee(nodes, leg, height=0.25)
    np.testing.assert_allclose(knee, [0.25, 0.05], atol=2e-3)
    hip = rules.hip(ankle, knee, np.array([[0.44, 0.0], [0.46, 0.0], [0.9, 0.0]]), height=0.45)
    # height from the nodes, lateral extrapolated along the ankle-knee line
    np.testing.assert_allclose(hip, [0.45, 0.1 - 0.2 * 0.45], atol=3e-3)
    assert rules.ankle(np.empty((0, 2)), leg) is None


def test_arm_joints_take_the_top_node_and_the_nodes_nearest_the_joints_places():
    # a straight arm from the armpit (0.6, 0.2) to the hand's tip (0.2, 0.4):
    # the line is extended past the armpit to the shoulders' height
    arm = _chain((0.2, 0.4), (0.6, 0.2))
    along = lambda t: (0.6 - 0.4 * t, 0.2 + 0.2 * t)  # noqa: E731  t = 0 at the armpit
    top = along(-0.2)  # above the armpit, on the extended line
    nodes = np.array([top, along(0.1), along(0.3), along(0.7), along(0.95), (0.9, 0.0)])
    joints = arms.arm_joints(nodes, arm, extension=0.12)
    np.testing.assert_allclose(joints["shoulder"], top, atol=1e-9)
    # from the top node (t = -0.2) to the tip (t = 1) the wrist lies at 0.74
    # of the way (t = 0.69) and the elbow at 0.32 (t = 0.18): the nodes at
    # t = 0.7 and t = 0.1 are nearest; t = 0.95 is the hand
    np.testing.assert_allclose(joints["wrist"], along(0.7), atol=1e-9)
    np.testing.assert_allclose(joints["elbow"], along(0.1), atol=1e-9)
    # fewer nodes than joints: the top one is the shoulder, the other the wrist
    two = arms.arm_joints(nodes[[0, 3]], arm, extension=0.12)
    assert set(two) == {"shoulder", "wrist"}
    np.testing.assert_allclose(two["wrist"], along(0.7), atol=1e-9)
    assert arms.arm_joints(np.array([[0.9, 0.0]]), arm, extension=0.12) == {}


def test_head_is_mean_of_two_highest_nodes_or_below_the_vertex():
    line = _chain((1.0, 0.0), (0.8, 0.0))
    nodes = np.array([[0.97, 0.01], [0.91, -0.01], [0.5, 0.0]])
    np.testing.assert_allclose(rules.head(nodes, line), [0.94, 0.0], atol=1e-9)
    np.testing.assert_allclose(rules.head(nodes, line, vertex_offset=0.07), [0.93, 0.0], atol=3e-3)


def test_shoulder_found_where_the_arm_axis_leaves_the_hull():
    hull = shapely.box(0.0, -0.3, 0.8, 0.3)  # (height, lateral): top of the body at 0.8
    # an arm straight up at lateral 0.25 whose skeleton then bends into the torso
    arm = np.vstack([_chain((0.4, 0.25), (0.65, 0.25)), _chain((0.655, 0.24), (0.7, 0.0))])
    start, direction = arms.arm_axis(arm, length=0.2)
    np.testing.assert_allclose(start, [0.6, 0.25], atol=1e-9)
    np.testing.assert_allclose(direction, [1.0, 0.0], atol=1e-9)
    shoulder = arms.shoulder_from_hull(start, direction, hull, depth=0.04)
    np.testing.assert_allclose(shoulder, [0.76, 0.25], atol=0.003)


def test_fill_missing_between_then_mirror_then_typical():
    found = {
        "left_shoulder": np.array([0.8, 0.1]),
        "left_wrist": np.array([0.5, 0.24]),
        "right_wrist": np.array([0.5, -0.2]),
    }
    markers, flags = refine.fill_missing(found, midline=0.01)
    np.testing.assert_allclose(markers["left_elbow"], [0.65, 0.17])  # between neighbours
    np.testing.assert_allclose(markers["right_shoulder"], [0.8, -0.08])  # mirrored
    np.testing.assert_allclose(markers["head"], [refine.TYPICAL_POSITIONS["head"][0], 0.01])
    assert set(markers) == set(MARKER_NAMES)
    assert flags["left_shoulder"] == [] and flags["right_wrist"] == []
    assert all(FLAG_INFERRED in flags[n] for n in MARKER_NAMES if n not in found)


def test_arm_visibility_and_proportions():
    assert arms.visible_arm_joints(0.42) == ("shoulder", "elbow", "wrist")
    assert arms.visible_arm_joints(0.22) == ("shoulder", "elbow")
    assert arms.visible_arm_joints(0.33, 0.5) == ("shoulder", "elbow")  # shorter than the other
    assert arms.visible_arm_joints(0.1) == ("shoulder",)
    path = np.array([[0.8, 0.1], [0.6, 0.1], [0.36, 0.1]])  # shoulder to fingertips
    joints = arms.arm_by_proportions(path, 0.44)
    np.testing.assert_allclose(joints["shoulder"], [0.8, 0.1])
    np.testing.assert_allclose(joints["elbow"], [0.8 - arms.ELBOW_FRACTION * 0.44, 0.1])
    np.testing.assert_allclose(joints["wrist"], [0.8 - arms.WRIST_FRACTION * 0.44, 0.1])
    # segment proportions: elbow about a third, wrist three quarters down the arm
    assert 0.3 < arms.ELBOW_FRACTION < 0.4 and 0.7 < arms.WRIST_FRACTION < 0.76
    # a truncated arm with the other arm's reach: joints never beyond its end
    short = arms.arm_by_proportions(path[:2], 0.44, joints=("shoulder", "wrist"))
    np.testing.assert_allclose(short["wrist"], [0.6, 0.1])
    # a bent arm: the wrist follows the path, not the chord
    bent = np.array([[0.8, 0.1], [0.6, 0.2], [0.4, 0.1]])
    wrist = arms.arm_by_proportions(bent, polyline_length(bent))["wrist"]
    assert wrist[1] > 0.1 + 1e-3


def _stick_hull(graph):
    """Limbs 0.04 thick and a block of chest and shoulders up to height 0.8."""
    limbs = shapely.buffer(shapely.MultiLineString([graph.nodes[e] for e in graph.edges]), 0.02)
    return shapely.union(limbs, shapely.box(0.5, -0.2, 0.8, 0.2))


def test_label_markers_on_a_stick_figure():
    graph = stick_figure()
    som = np.array(
        [
            [0.04, 0.085],
            [0.04, -0.085],
            [0.25, 0.03],
            [0.25, -0.03],
            [0.5, 0.0],
            [0.95, 0.0],
            [0.9, 0.0],
            [0.45, 0.27],
            [0.55, 0.21],
            [0.6, 0.19],
            [0.45, -0.27],
            [0.55, -0.21],
            [0.6, -0.19],
        ]
    )
    hull = _stick_hull(graph)
    thesis_knees = LabelRules(
        knee_height=0.25, arm_rule="som", ankle_height=None, head_offset=None, hip_rule="ankle_knee"
    )
    labelling = label_markers(som, graph, thesis_knees, hull=hull)
    markers, flags, parts = labelling.markers, labelling.flags, labelling.parts
    assert not any(flags.values())
    np.testing.assert_allclose(markers["left_ankle"], [0.04, 0.09 - 0.04 * 0.04 / 0.295], atol=2e-3)
    assert markers["left_knee"][0] == pytest.approx(0.25, abs=0.003)
    assert markers["head"][0] == pytest.approx(0.925, abs=1e-6)
    for side, sign in (("left", 1), ("right", -1)):
        assert sign * markers[f"{side}_hip"][1] > 0
        assert sign * markers[f"{side}_wrist"][1] > sign * markers[f"{side}_elbow"][1]
        assert 0.7 < markers[f"{side}_shoulder"][0] < 0.8
    assert set(parts["node_parts"][:2]) == {"left_leg", "right_leg"}


def test_thesis_labelling_reads_each_hips_side_and_the_heads_own_nodes():
    graph = stick_figure()
    som = np.array(
        [
            [0.04, 0.085],
            [0.04, -0.085],
            [0.25, 0.06],
            [0.32, 0.05],
            [0.25, -0.06],
            [0.32, -0.05],
            [0.49, 0.04],  # the left hip's nodes
            [0.55, 0.04],
            [0.41, -0.04],  # the right hip's
            [0.47, -0.04],
            [0.95, 0.0],  # the head's own node
            [0.8, 0.0],  # the neck: on the head's limb, below the head
            [0.52, 0.25],  # wrists at the hip line: not hip nodes
            [0.52, -0.25],
        ]
    )
    labelling = label_markers(som, graph, THESIS_RULES, hull=_stick_hull(graph))
    markers = labelling.markers
    # each hip's height is the mean of the two nodes of its side nearest 0.515
    assert markers["left_hip"][0] == pytest.approx(0.52, abs=1e-9)
    assert markers["right_hip"][0] == pytest.approx(0.44, abs=1e-9)
    # the head is its one node above the neck, not the mean with the neck's
    assert markers["head"][0] == pytest.approx(0.95, abs=1e-9)
    # the knees: mean height of the two leg nodes nearest 0.285
    assert markers["left_knee"][0] == pytest.approx(0.285, abs=5e-3)  # centred on the leg


def test_label_markers_fills_a_missing_arm_from_the_other_side():
    graph = stick_figure()
    graph = graph.subgraph(~((graph.nodes[:, 1] < -0.15) & (graph.nodes[:, 0] < 0.7)))  # no R arm
    labelling = label_markers(np.array([[0.5, 0.0]]), graph, hull=_stick_hull(graph))
    markers, flags = labelling.markers, labelling.flags
    for joint in ("elbow", "wrist"):
        assert FLAG_INFERRED in flags[f"right_{joint}"]
        assert FLAG_INFERRED not in flags[f"left_{joint}"]
        np.testing.assert_allclose(
            markers[f"right_{joint}"], refine.mirror(markers[f"left_{joint}"])
        )
    # the shoulder is still in the hull: found by climbing from the mirrored armpit
    assert not flags["right_shoulder"]
    np.testing.assert_allclose(
        markers["right_shoulder"], refine.mirror(markers["left_shoulder"]), atol=0.005
    )


def test_knee_above_a_short_leg_line_is_on_its_continuation():
    leg = _chain((0.0, 0.1), (0.2, 0.06))  # joins the torso at 0.2, below the knee
    knee = rules.point_at_height(leg, 0.25)
    np.testing.assert_allclose(knee, [0.25, 0.05], atol=2e-3)


def test_across_body_is_a_fraction_of_the_way_to_the_side():
    hull = shapely.box(0.0, -0.2, 1.0, 0.1)  # (height, lateral): sides at -0.2 and +0.1
    left = rules.across_body(hull, 0.5, 0.0, "left", fraction=0.4)
    right = rules.across_body(hull, 0.5, 0.0, "right", fraction=0.4)
    np.testing.assert_allclose(left, [0.5, 0.04], atol=1e-3)
    np.testing.assert_allclose(right, [0.5, -0.08], atol=1e-3)
    assert rules.across_body(hull, 0.5, 0.5, "left", fraction=0.4) is None  # midline outside
    with pytest.raises(InputError, match="side"):
        rules.across_body(hull, 0.5, 0.0, 1, fraction=0.4)


def test_label_rules_are_frozen_checked_and_have_presets():
    assert PRESETS == {"geomark": GEOMARK_RULES, "thesis": THESIS_RULES}
    assert as_rules(None) is GEOMARK_RULES and as_rules("thesis") is THESIS_RULES
    # the thesis' 0.25 and 0.45 in its space of ~1.14 statures (params' notes)
    assert (THESIS_RULES.knee_height, THESIS_RULES.hip_height) == (0.285, 0.515)
    assert THESIS_RULES.hip_rule == "ankle_knee" and THESIS_RULES.arm_rule == "som"
    changed = THESIS_RULES.replace(knee_height=0.3)
    assert changed.knee_height == 0.3 and changed.hip_rule == "ankle_knee"
    with pytest.raises(dataclasses.FrozenInstanceError):
        GEOMARK_RULES.knee_height = 0.3
    with pytest.raises(InputError, match="label rules"):
        GEOMARK_RULES.replace(knee=0.3)
    bad = [
        ({"knee_height": 2.0}, r"expected knee_height in \(0, 1\), got 2.0"),
        ({"hip_height": 0}, "hip_height"),
        ({"ankle_height": -0.1}, "ankle_height"),
        ({"head_offset": 1.0}, r"head_offset in \[0, 1\)"),
        ({"arm_extension": float("inf")}, "arm_extension"),
        ({"min_limb_length": "0.03"}, "min_limb_length"),
        ({"knee_height": True}, "knee_height"),
        ({"shoulder_rule": "top"}, "shoulder_rule one of 'axis', 'width', 'som', got 'top'"),
        ({"leg_candidates": None}, "leg_candidates"),
    ]
    for change, message in bad:
        with pytest.raises(InputError, match=message):
            LabelRules(**change)
    with pytest.raises(InputError, match="expected rules"):
        as_rules({"knee_height": 0.3})
