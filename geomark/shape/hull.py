"""Functions dealing with the 2-D alpha hull of projected body points.

The thesis outlines the coronal projection with an alpha hull of
radius 0.025 in the normalised space and drops the SOM nodes and lattice links
that fall outside it.  The hull here is the union of the Delaunay triangles
whose circumradius is below ``alpha``: the same region ``alphashape`` builds,
computed with array operations instead of a loop over triangles.

Alpha convention: geomark's ``alpha`` is a RADIUS in the units of the points
(normalised height units by default).  ``alphashape.alphashape(points, a)``
keeps triangles of circumradius below ``1 / a``, so geomark's ``alpha=r``
equals alphashape's ``a = 1 / r`` (0.025 -> 40).
"""

from __future__ import annotations

import warnings

import numpy as np
import shapely
from scipy.spatial import Delaunay, QhullError
from shapely.geometry import MultiPolygon, Polygon

from .._validation import check_points
from ..errors import InputError

#: Alpha-hull radius of the thesis, in normalised height units.
ALPHA = 0.025


def alpha_hull(points, *, alpha=ALPHA, triangulation="geos", decimate=None):
    """Alpha hull of 2-D points: union of Delaunay triangles of circumradius < alpha.

    Parameters
    ----------
    points : (n, 2) float
        Projected points, e.g. in the thesis' normalised coronal space.
    alpha : float, optional
        Radius: triangles whose circumcircle is at least this large are left
        out.  alphashape's parameter for the same hull is ``1 / alpha``.
    triangulation : {"geos", "qhull"}, optional
        Delaunay triangulator: GEOS (``shapely.delaunay_triangles``) or Qhull
        (``scipy.spatial.Delaunay``).  Both give the same polygon, up to ties
        between co-circular points, Qhull's rings starting at other vertices.
        On the projection of data_samples/subject_002.ply Qhull takes 27 %
        fewer instructions for the exact hull (211 k points) and 23 % fewer
        thinned at alpha / 5 (valgrind's callgrind), but on a loaded machine
        GEOS took 15 % less CPU time, thinned, as it does on the uniform
        silhouette of benchmarks/bench_hull.py: GEOS stays the default.
    decimate : float or None, optional
        Off (``None``) by default, and the hull is then exact.  A cell size
        ``s`` (below ``alpha / 2``) thins the interior before triangulating:
        every point in an ``s x s`` grid cell next to an empty cell is kept,
        and one point of each other cell.  Several times faster on dense
        clouds and close to exact, but lossy (see benchmarks/bench_hull.py).

    Returns
    -------
    shapely.geometry.Polygon or shapely.geometry.MultiPolygon
        Always one of these two types; an empty Polygon when the points span
        no area.  Holes (e.g. the gap closed off between arm and torso, the
        thesis' "internal alpha hulls") are kept as interior rings.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.linspace(0.0, 1.0, 41)
    >>> square = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    >>> round(alpha_hull(square, alpha=0.1).area, 6)
    1.0
    """
    points = check_points(points, dim=2, min_points=0)
    alpha = _check_alpha(alpha)
    if decimate is not None:
        points = _thin_interior(points, float(decimate))
    points = _distinct(points)
    triangles, neighbours = _delaunay(points, triangulation)
    kept = _circumradius(points[triangles]) < alpha
    # Side k of a triangle runs from its corner k to corner k + 1, with the
    # triangle on its left, and faces corner k + 2; it lies on the boundary of
    # the union unless the triangle across it is kept too.
    across = neighbours[:, [2, 0, 1]]
    triangle, side = np.nonzero(kept[:, None] & ~(kept[across] & (across >= 0)))
    start = points[triangles[triangle, side]]
    end = points[triangles[triangle, (side + 1) % 3]]
    if not len(start):
        return Polygon()
    faces = shapely.get_parts(shapely.polygonize(shapely.linestrings(np.stack([start, end], 1))))
    # The boundary splits the plane into faces wholly in the union or wholly
    # out (holes come back as faces too).  A face is in when its
    # counter-clockwise shell runs along the boundary the same way as the
    # sides above, i.e. with kept triangles on its left.
    shells = shapely.get_exterior_ring(shapely.orient_polygons(faces))
    first_side = np.stack([shapely.get_point(shells, 0), shapely.get_point(shells, 1)], axis=1)
    probes = _side_keys(shapely.get_coordinates(first_side.ravel()).reshape(-1, 2, 2))
    inside = np.isin(probes, _side_keys(np.stack([start, end], 1)))
    return _as_polygonal(shapely.union_all(faces[inside]))


def alpha_hull_reference(points, *, alpha=ALPHA):
    """The alpha hull by ``alphashape.alphashape(points, 1 / alpha)``.

    The slow, independent reference that :func:`alpha_hull` is tested and
    benchmarked against, normalised to a Polygon or MultiPolygon.

    Parameters
    ----------
    points : (n, 2) float
    alpha : float, optional
        Radius, as in :func:`alpha_hull`.

    Returns
    -------
    shapely.geometry.Polygon or shapely.geometry.MultiPolygon

    Notes
    -----
    alphashape unions every face its boundary edges enclose, so it FILLS
    interior holes; compare against ``alpha_hull`` on hole-free shapes, or
    against :func:`fill_holes` of it.
    """
    import alphashape

    points = check_points(points, dim=2)
    with warnings.catch_warnings():
        # alphashape builds each circumcentre with numpy.matrix.
        warnings.simplefilter("ignore", PendingDeprecationWarning)
        result = alphashape.alphashape(points, 1.0 / _check_alpha(alpha))
    return _as_polygonal(result)


def prune_nodes(nodes, hull):
    """Which nodes lie inside (or on) the hull; the thesis drops the others.

    Parameters
    ----------
    nodes : (k, 2) float
    hull : shapely Polygon or MultiPolygon

    Returns
    -------
    keep : (k,) bool

    Examples
    --------
    >>> from shapely.geometry import box
    >>> prune_nodes([[0.5, 0.5], [2.0, 0.5]], box(0, 0, 1, 1)).tolist()
    [True, False]
    """
    nodes = check_points(nodes, dim=2, min_points=0, name="nodes")
    return shapely.covers(hull, shapely.points(nodes))


def prune_links(nodes, links, hull):
    """Which links have their midpoint inside (or on) the hull; the thesis drops the others.

    ``nodes`` and ``hull`` are as for :func:`prune_nodes`; ``links`` (m, 2)
    int are node index pairs (for the 1-D SOM lattice ``(i, i + 1)``). Returns
    ``keep``, (m,) bool.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> prune_links([[0.2, 0.5], [0.8, 0.5], [3.0, 0.5]], [[0, 1], [1, 2]], box(0, 0, 1, 1))
    array([ True, False])
    """
    nodes = check_points(nodes, dim=2, min_points=0, name="nodes")
    links = np.asarray(links)
    if links.size == 0:
        return np.zeros(0, dtype=bool)
    if links.ndim != 2 or links.shape[1] != 2 or not np.issubdtype(links.dtype, np.integer):
        raise InputError(f"expected links as an (m, 2) int array, got {links.dtype} {links.shape}")
    if links.min() < 0 or links.max() >= len(nodes):
        raise InputError(
            f"expected link indices in [0, {len(nodes)}), got {links.min()}..{links.max()}"
        )
    midpoints = 0.5 * (nodes[links[:, 0]] + nodes[links[:, 1]])
    return shapely.covers(hull, shapely.points(midpoints))


def hull_parts(hull):
    """The hull's polygons, largest area first.

    Parameters
    ----------
    hull : shapely Polygon or MultiPolygon

    Returns
    -------
    list of shapely.geometry.Polygon
        Empty for an empty hull.
    """
    parts = [p for p in shapely.get_parts(hull) if not p.is_empty]
    return sorted(parts, key=lambda p: -p.area)


def fill_holes(hull):
    """The hull with its interior rings removed (what alphashape returns)."""
    return _as_polygonal(shapely.union_all([Polygon(p.exterior) for p in hull_parts(hull)]))


def _delaunay(points, method):
    """Delaunay triangles of distinct, (x, y)-sorted points, counter-clockwise.

    Returns ``(triangles, neighbours)``, (m, 3) int each: the corners of every
    triangle, and the triangle across the side facing each corner (-1 on the
    convex hull).
    """
    if len(points) < 3:
        triangles = neighbours = np.zeros((0, 3), dtype=np.intp)
    elif method == "qhull":
        try:
            triangulation = Delaunay(points)
            triangles, neighbours = triangulation.simplices, triangulation.neighbors
        except QhullError:  # all points on one line: no triangles
            triangles = neighbours = np.zeros((0, 3), dtype=np.intp)
    elif method == "geos":
        collection = shapely.delaunay_triangles(shapely.multipoints(points))
        corners = shapely.get_coordinates(collection).reshape(-1, 4, 2)[:, :3]
        triangles = _indices_of(points, corners)
        neighbours = _neighbours(triangles, len(points))
    else:
        raise InputError(f"expected triangulation 'geos' or 'qhull', got {method!r}")
    clockwise = _cross(points[triangles]) < 0
    triangles[clockwise] = triangles[clockwise][:, [0, 2, 1]]
    neighbours[clockwise] = neighbours[clockwise][:, [0, 2, 1]]
    return triangles, neighbours


def _indices_of(points, coords):
    """Row of ``points`` (distinct, (x, y)-sorted) equal to each coordinate pair.

    GEOS copies the input coordinates exactly, so a binary search on x and a
    step past equal x values find every one.
    """
    last = len(points) - 1
    index = np.minimum(np.searchsorted(points[:, 0], coords[..., 0]), last)
    miss = (points[index] != coords).any(axis=-1)
    while miss.any():
        if (index[miss] == last).any():
            raise InputError("expected GEOS to return input coordinates, got new ones")
        index[miss] += 1
        miss = (points[index] != coords).any(axis=-1)
    return index


def _neighbours(triangles, n_points):
    """(m, 3) int : the triangle across the side facing each corner, -1 where none.

    Two triangles share a side when they share its two corners: sorting the
    sides' corner pairs puts the two copies of each inner side next to each other.
    """
    ends = np.sort(triangles[:, [[1, 2], [2, 0], [0, 1]]], axis=-1).reshape(-1, 2)
    codes = ends[:, 0].astype(np.int64) * n_points + ends[:, 1]
    order = np.argsort(codes, kind="stable")
    pair = np.flatnonzero(codes[order][1:] == codes[order][:-1])
    neighbours = np.full(len(codes), -1, dtype=np.intp)
    neighbours[order[pair]] = order[pair + 1] // 3
    neighbours[order[pair + 1]] = order[pair] // 3
    return neighbours.reshape(-1, 3)


def _circumradius(corners):
    """Circumradius R = abc / (4 area) of (m, 3, 2) triangles; inf when flat."""
    ab = corners[:, 1] - corners[:, 0]
    ac = corners[:, 2] - corners[:, 0]
    bc = corners[:, 2] - corners[:, 1]
    cross = np.abs(_cross(corners))  # twice the area
    sides = np.sqrt((ab**2).sum(1) * (ac**2).sum(1) * (bc**2).sum(1))
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = sides / (2.0 * cross)
    return np.where(cross > 0, radius, np.inf)


def _cross(corners):
    """Twice the signed area of (m, 3, 2) triangles, > 0 counter-clockwise."""
    ab = corners[:, 1] - corners[:, 0]
    ac = corners[:, 2] - corners[:, 0]
    return ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]


def _side_keys(sides):
    """One hashable 32-byte key per directed side, (m, 2, 2) float -> (m,)."""
    return np.ascontiguousarray(sides, dtype=np.float64).reshape(-1, 4).view("V32").ravel()


def _distinct(points):
    """Points without exact duplicates, sorted by (x, y).

    Duplicates cannot change the hull but cost triangulation time; sorting complex
    numbers is several times faster than ``np.unique(axis=0)``.
    """
    key = np.sort(points[:, 0] + 1j * points[:, 1])
    key = key[np.concatenate([key[:1] == key[:1], key[1:] != key[:-1]])]
    return np.column_stack([key.real, key.imag])


def _thin_interior(points, size):
    """Keep every point of cells next to an empty cell, one point of each other cell.

    The one point is the cell's least in (x, y) order, so that the thinned
    set does not depend on the order of ``points``. The hull's edge is drawn
    from points near empty space, which all stay.
    Where every cell is occupied, one point per cell leaves no empty circle
    wider than ``size * sqrt(2)``, so no hole opens there while
    ``size < alpha / sqrt(2)``.
    """
    if not size > 0:
        raise InputError(f"expected decimate as a cell size > 0 or None, got {size}")
    if not len(points):
        return points
    # numpy reduces single columns many times faster than the rows of an (n, 2) array
    lowest = np.array([points[:, 0].min(), points[:, 1].min()])
    cells = np.floor((points - lowest) / size).astype(np.int64)
    shape = np.array([cells[:, 0].max(), cells[:, 1].max()]) + 3  # empty cells around
    occupied = np.zeros(shape, dtype=bool)
    occupied[cells[:, 0] + 1, cells[:, 1] + 1] = True
    surrounded = np.ones((shape[0] - 2, shape[1] - 2), dtype=bool)
    for di in range(3):
        for dj in range(3):
            surrounded &= occupied[di : di + shape[0] - 2, dj : dj + shape[1] - 2]
    inner = surrounded[cells[:, 0], cells[:, 1]]
    # each surrounded cell's least point, by np.minimum.at rather than a sort
    key = cells[inner, 0] * shape[1] + cells[inner, 1]
    x, y = points[inner, 0], points[inner, 1]
    least_x = np.full(shape[0] * shape[1], np.inf)
    np.minimum.at(least_x, key, x)
    tied = x == least_x[key]
    least_y = np.full(len(least_x), np.inf)
    np.minimum.at(least_y, key[tied], y[tied])
    cell = np.flatnonzero(least_y < np.inf)
    return np.vstack([points[~inner], np.column_stack([least_x[cell], least_y[cell]])])


def _check_alpha(alpha):
    alpha = float(alpha)
    if not (alpha > 0 and np.isfinite(alpha)):
        raise InputError(f"expected alpha as a radius > 0, got {alpha}")
    return alpha


def _as_polygonal(geometry):
    """Polygon or MultiPolygon from any shapely result (lines/points dropped)."""
    if isinstance(geometry, (Polygon, MultiPolygon)):
        return geometry
    # Two levels: a collection may hold multi-polygons.
    parts = shapely.get_parts(shapely.get_parts(geometry))
    polygons = [g for g in parts if isinstance(g, Polygon) and not g.is_empty]
    if not polygons:
        return Polygon()
    return polygons[0] if len(polygons) == 1 else MultiPolygon(polygons)
