"""Tests of geomark.shape.skeleton: scan-line and Voronoi medial axes as graphs."""

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon, box

from geomark.errors import InputError
from geomark.shape import SkeletonGraph, scanline_medial_axis, voronoi_medial_axis

# Coordinates are (column 0 = height, column 1 = lateral) as in the thesis'
# normalised space, so shapely's "x" is the height here.
RECTANGLE = box(0.0, -0.05, 1.0, 0.05)  # long along column 0, centre line column 1 = 0


def _inverted_y(width=0.06):
    """Two legs from (0, -+0.3) meeting at (0.5, 0), then a stem up to (1, 0)."""
    legs = LineString([(0.0, -0.3), (0.5, 0.0), (0.0, 0.3)])
    stem = LineString([(0.5, 0.0), (1.0, 0.0)])
    return legs.union(stem).buffer(width, cap_style="flat", join_style="mitre")


def test_graph_helpers_on_a_known_graph():
    # A "T" (0-1-2 with 3 hanging off 1) plus a separate triangle 4-5-6.
    nodes = [[0, 0], [1, 0], [2, 0], [1, 1], [5, 0], [6, 0], [5, 1]]
    edges = [[0, 1], [1, 2], [1, 3], [4, 5], [5, 6], [6, 4]]
    g = SkeletonGraph(nodes, edges)
    np.testing.assert_array_equal(g.degree(), [1, 3, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(g.endpoints(), [0, 2, 3])
    np.testing.assert_array_equal(g.junctions(), [1])
    assert [sorted(a.tolist()) for a in g.adjacency()] == [
        [1],
        [0, 2, 3],
        [1],
        [1],
        [5, 6],
        [4, 6],
        [4, 5],
    ]
    paths = sorted(sorted(p.tolist()) for p in g.paths())
    assert paths == [[0, 1], [1, 2], [1, 3], [4, 4, 5, 6]]
    assert sum(len(p) for p in g.polylines()) == 10
    np.testing.assert_allclose(g.edge_lengths(), [1, 1, 1, 1, np.sqrt(2), 1])
    sub = g.subgraph([True, True, True, False, False, False, False])
    np.testing.assert_array_equal(sub.edges, [[0, 1], [1, 2]])


def test_graph_rejects_bad_edges():
    with pytest.raises(InputError, match="expected edge indices"):
        SkeletonGraph([[0.0, 0.0]], [[0, 1]])


def test_scanline_axis_of_a_rectangle_is_its_centre_line():
    g = scanline_medial_axis(RECTANGLE, spacing=0.01)
    assert len(g.nodes) == 100
    np.testing.assert_allclose(g.nodes[:, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(g.nodes[:, 0], np.arange(100) * 0.01 + 0.005)
    np.testing.assert_allclose(g.radius, 0.05)
    # One chain from bottom to top.
    assert len(g.edges) == 99 and len(g.endpoints()) == 2 and len(g.junctions()) == 0
    assert len(g.paths()) == 1


def test_scanline_axis_along_the_other_axis():
    g = scanline_medial_axis(box(0.4, -1.0, 0.6, 1.0), spacing=0.05, axis=1)
    np.testing.assert_allclose(g.nodes[:, 0], 0.5)
    assert np.all(np.diff(g.nodes[:, 1]) > 0)
    assert len(g.paths()) == 1


def test_scanline_axis_of_an_inverted_y_has_two_leg_branches():
    g = scanline_medial_axis(_inverted_y(), spacing=0.01)
    assert len(g.junctions()) == 1
    ends = g.nodes[g.endpoints()]
    assert len(ends) == 3
    # Two leg ends at the bottom, one each side; the stem end at the top.
    bottom = ends[ends[:, 0] < 0.5]
    assert len(bottom) == 2 and np.sign(bottom[:, 1]).tolist() in ([-1, 1], [1, -1])
    assert ends[:, 0].max() > 0.95
    # Below the crotch each scan line cuts both legs.
    low = g.nodes[g.nodes[:, 0] < 0.3]
    assert np.sum(low[:, 1] > 0) == np.sum(low[:, 1] < 0) > 0
    assert len(g.paths()) == 3


def test_scanline_axis_round_a_hole_is_a_cycle():
    ring = box(0.0, -0.3, 1.0, 0.3).difference(box(0.3, -0.1, 0.7, 0.1))
    g = scanline_medial_axis(ring, spacing=0.02)
    assert len(g.edges) == len(g.nodes)  # connected, with exactly one loop
    assert len(g.junctions()) == 2


def test_voronoi_axis_of_a_rectangle_lies_near_its_centre_line():
    g = voronoi_medial_axis(RECTANGLE, spacing=0.005)
    assert np.abs(g.nodes[:, 1]).max() < 0.005
    # Corner spurs are pruned; the axis spans the middle, a half-width from each end.
    assert len(g.junctions()) == 0 and len(g.endpoints()) == 2
    assert g.nodes[:, 0].min() < 0.06 and g.nodes[:, 0].max() > 0.94
    np.testing.assert_allclose(g.radius[np.abs(g.nodes[:, 0] - 0.5) < 0.3], 0.05, atol=0.003)


def test_voronoi_pruning_off_keeps_the_corner_branches():
    g = voronoi_medial_axis(RECTANGLE, spacing=0.005, prune=0.0)
    assert len(g.endpoints()) >= 4
    assert np.abs(g.nodes[:, 1]).max() > 0.03


def test_voronoi_axis_of_an_inverted_y_has_three_branches():
    g = voronoi_medial_axis(_inverted_y(), spacing=0.005)
    assert len(g.endpoints()) == 3 and len(g.junctions()) == 1
    junction = g.nodes[g.junctions()[0]]
    assert abs(junction[1]) < 0.02 and 0.4 < junction[0] < 0.6


def test_empty_hull_gives_an_empty_graph():
    for axis_fn in (scanline_medial_axis, voronoi_medial_axis):
        g = axis_fn(Polygon())
        assert g.nodes.shape == (0, 2) and g.edges.shape == (0, 2)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: scanline_medial_axis(RECTANGLE, spacing=0), "expected spacing"),
        (lambda: scanline_medial_axis(RECTANGLE, axis=2), "expected axis"),
        (lambda: voronoi_medial_axis(RECTANGLE, prune=-1), "expected prune"),
    ],
)
def test_bad_parameters_raise(call, match):
    with pytest.raises(InputError, match=match):
        call()


def _chain(start, end, step=0.005):
    n = max(2, int(np.ceil(np.linalg.norm(np.subtract(end, start)) / step)) + 1)
    return np.linspace(start, end, n)


def test_limbs_run_from_extremities_and_spurs_are_dropped():
    trunk = _chain((0.0, 0.0), (0.5, 0.0))  # a "Y": trunk and two branches
    branches = [_chain((1.0, s * 0.2), (0.505, s * 0.005)) for s in (1, -1)]
    spur = _chain((0.3, 0.01), (0.3, 0.005))  # a 0.005 long boundary-noise spur
    chains = [trunk, *branches, spur]
    offsets = np.cumsum([0] + [len(c) for c in chains])
    edges = [(o + i, o + i + 1) for o, c in zip(offsets, chains) for i in range(len(c) - 1)]
    # branches and spur joined to the trunk's top and to its node 60
    edges += [(offsets[2] - 1, offsets[1] - 1), (offsets[3] - 1, offsets[1] - 1)]
    edges += [(offsets[4] - 1, 60)]
    graph = SkeletonGraph(np.concatenate(chains), edges)
    limbs = graph.limbs(min_length=0.03)
    ends = sorted(tuple(np.round(graph.nodes[limb[0]], 3)) for limb in limbs)
    # the spur neither counts as a limb nor cuts the trunk at its junction
    assert ends == [(0.0, 0.0), (1.0, -0.2), (1.0, 0.2)]
    trunk_limb = next(limb for limb in limbs if graph.nodes[limb[0], 0] == 0.0)
    assert len(trunk_limb) == len(trunk) - 1  # up to, not including, the junction
    # without a minimum length the spur is a limb of its own
    assert len(graph.limbs()) == 4
