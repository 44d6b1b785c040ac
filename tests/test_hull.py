"""Tests of geomark.shape.hull: the vectorised alpha hull and node/link pruning."""

import numpy as np
import pytest
from shapely.geometry import MultiPoint, MultiPolygon, Point, Polygon, box

import geomark.shape.hull as gh
from geomark.errors import InputError


def _grid(x0, x1, y0, y1, step):
    """Points on a regular grid covering [x0, x1] x [y0, y1]."""
    xs = np.arange(x0, x1 + step / 2, step)
    ys = np.arange(y0, y1 + step / 2, step)
    return np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)


def _annulus(n=6000, inner=0.5, outer=1.0, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-outer, outer, (4 * n, 2))
    r = np.hypot(p[:, 0], p[:, 1])
    return p[(r > inner) & (r < outer)][:n]


def _y_shape(n=5000, seed=1):
    """Points uniform in an upside-down "Y": two legs from a common stem."""
    rng = np.random.default_rng(seed)
    p = rng.uniform((0.0, -0.5), (1.0, 0.5), (8 * n, 2))
    stem = (p[:, 0] > 0.5) & (np.abs(p[:, 1]) < 0.1)
    legs = (p[:, 0] <= 0.5) & (np.abs(np.abs(p[:, 1]) - 0.4 * (0.5 - p[:, 0]) - 0.05) < 0.05)
    return p[stem | legs][:n]


TRIANGULATIONS = pytest.mark.parametrize("triangulation", ["geos", "qhull"])


@TRIANGULATIONS
def test_dense_square_is_the_square(triangulation):
    hull = gh.alpha_hull(_grid(0.0, 1.0, 0.0, 1.0, 0.02), alpha=0.05, triangulation=triangulation)
    assert isinstance(hull, Polygon)
    assert hull.area == pytest.approx(1.0)
    assert hull.symmetric_difference(box(0, 0, 1, 1)).area < 1e-9
    assert len(hull.interiors) == 0


def test_duplicates_do_not_change_the_hull():
    points = _grid(0.0, 1.0, 0.0, 1.0, 0.05)
    hull = gh.alpha_hull(np.vstack([points, points[::3]]), alpha=0.1)
    assert hull.symmetric_difference(gh.alpha_hull(points, alpha=0.1)).area < 1e-12


@TRIANGULATIONS
def test_annulus_keeps_its_hole(triangulation):
    hull = gh.alpha_hull(_annulus(), alpha=0.08, triangulation=triangulation)
    assert isinstance(hull, Polygon)
    assert len(hull.interiors) == 1
    hole = Polygon(hull.interiors[0])
    # The hole is the inner disc, its rim through the innermost samples.
    assert hole.contains(Point(0.0, 0.0))
    assert np.pi * 0.5**2 * 0.95 < hole.area < np.pi * 0.55**2
    assert hull.area == pytest.approx(np.pi * 0.75, rel=0.05)


@TRIANGULATIONS
def test_two_blobs_make_a_multipolygon(triangulation):
    rng = np.random.default_rng(2)
    points = np.vstack([rng.random((2000, 2)), rng.random((2000, 2)) + (3.0, 0.0)])
    hull = gh.alpha_hull(points, alpha=0.1, triangulation=triangulation)
    assert isinstance(hull, MultiPolygon)
    parts = gh.hull_parts(hull)
    assert len(parts) == 2
    assert all(p.area == pytest.approx(1.0, rel=0.05) for p in parts)
    assert parts[0].area >= parts[1].area


def test_small_alpha_gives_nothing_large_alpha_the_convex_hull():
    points = _annulus(2000)
    assert gh.alpha_hull(points, alpha=1e-4).is_empty
    assert isinstance(gh.alpha_hull(points, alpha=1e-4), Polygon)
    # Only slivers along the convex hull's edges have circumradii above 10.
    convex = MultiPoint(points).convex_hull
    assert 0.99 * convex.area < gh.alpha_hull(points, alpha=10.0).area <= convex.area + 1e-12


@pytest.mark.parametrize(
    "points", [np.zeros((0, 2)), [[0.0, 0.0], [1.0, 1.0]], [[0, 0], [1, 1], [2, 2], [3, 3]]]
)
@TRIANGULATIONS
def test_degenerate_inputs_give_an_empty_polygon(points, triangulation):
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    hull = gh.alpha_hull(points, alpha=0.5, triangulation=triangulation)
    assert isinstance(hull, Polygon) and hull.is_empty


def test_agrees_with_alphashape_reference():
    points = _y_shape()
    alpha = 0.04
    ref = gh.alpha_hull_reference(points, alpha=alpha)
    assert isinstance(ref, (Polygon, MultiPolygon))
    for triangulation in ("geos", "qhull"):
        fast = gh.alpha_hull(points, alpha=alpha, triangulation=triangulation)
        assert fast.area == pytest.approx(ref.area, rel=0.01)
        assert fast.symmetric_difference(ref).area < 0.01 * ref.area


def test_both_triangulations_give_the_same_polygon_vertex_for_vertex():
    # an annulus beside a Y: two parts and a hole, thinned as in the pipeline
    points = np.vstack([_y_shape(20000), _annulus(6000) * 0.3 + [0.5, 1.0]])
    geos, qhull = (
        gh.alpha_hull(points, alpha=0.04, decimate=0.008, triangulation=t)
        for t in ("geos", "qhull")
    )
    assert isinstance(geos, MultiPolygon) and sum(len(p.interiors) for p in geos.geoms) == 1
    # the same rings, each drawn from its own start: normalised, equal exactly
    assert geos.normalize().equals_exact(qhull.normalize(), tolerance=0)


def test_reference_fills_holes_ours_keep_them():
    points = _annulus(3000)
    fast = gh.alpha_hull(points, alpha=0.08)
    ref = gh.alpha_hull_reference(points, alpha=0.08)
    assert len(fast.interiors) == 1 and len(ref.interiors) == 0
    assert gh.fill_holes(fast).symmetric_difference(ref).area < 0.01 * ref.area


def test_interior_thinning_keeps_the_outline():
    points = _y_shape(20000)
    exact = gh.alpha_hull(points, alpha=0.04)
    coarse = gh.alpha_hull(points, alpha=0.04, decimate=0.004)
    # Thinning keeps every point next to empty space: the outline survives.
    assert exact.symmetric_difference(coarse).area < 1e-3 * exact.area


def test_prune_nodes_and_links():
    hull = box(0.0, 0.0, 1.0, 1.0).difference(box(0.4, 0.4, 0.6, 0.6))  # square with a hole
    nodes = np.array([[0.1, 0.1], [0.9, 0.1], [0.5, 0.5], [0.9, 0.9], [1.5, 0.9]])
    np.testing.assert_array_equal(gh.prune_nodes(nodes, hull), [True, True, False, True, False])
    links = np.array([[0, 1], [0, 3], [1, 3], [3, 4], [1, 4]])
    # Midpoints: (0.5, 0.1) in; (0.5, 0.5) in the hole; (0.9, 0.5) in;
    # (1.2, 0.9) out; (1.2, 0.5) out.
    keep = gh.prune_links(nodes, links, hull)
    np.testing.assert_array_equal(keep, [True, False, True, False, False])
    assert gh.prune_links(nodes, np.zeros((0, 2), dtype=int), hull).shape == (0,)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: gh.alpha_hull(np.zeros((5, 3))), "expected points"),
        (lambda: gh.alpha_hull(_grid(0, 1, 0, 1, 0.5), alpha=0), "expected alpha"),
        (lambda: gh.alpha_hull(_grid(0, 1, 0, 1, 0.5), decimate=-1.0), "expected decimate"),
        (lambda: gh.alpha_hull(_grid(0, 1, 0, 1, 0.5), triangulation="cgal"), "expected triang"),
        (lambda: gh.prune_links([[0.0, 0.0]], [[0, 1]], box(0, 0, 1, 1)), "expected link"),
        (lambda: gh.prune_links([[0.0, 0.0]], [[0.5, 0.0]], box(0, 0, 1, 1)), "expected links"),
    ],
)
def test_bad_input_raises(call, match):
    with pytest.raises(InputError, match=match):
        call()
