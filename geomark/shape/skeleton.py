"""Functions dealing with medial axes (skeletons) of the body's alpha hull.

The thesis centres the arm nodes on a medial axis of the hull
found by scan lines: lines across the body's long axis, cut by the hull, each
cut interval contributing its midpoint.  It also tried a pruned Voronoi
skeleton and found it weaker; both are here, and both return a
:class:`SkeletonGraph` (nodes and edges), not just points.

Coordinates are those of the hull, normally the thesis' normalised coronal
space: column 0 = height, column 1 = lateral.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from scipy.spatial import Voronoi, cKDTree

from ..errors import InputError
from .polyline import polyline_length


@dataclasses.dataclass
class SkeletonGraph:
    """A skeleton as an undirected graph.

    Parameters
    ----------
    nodes : (k, 2) float
        Node positions, in the coordinates of the hull.
    edges : (m, 2) int
        Node index pairs, each edge once.
    radius : (k,) float or None
        Local half-width of the shape at each node (half the scan-line
        interval, or the distance to the boundary for the Voronoi axis).

    Examples
    --------
    >>> g = SkeletonGraph(np.array([[0.0, 0], [1, 0], [2, 0], [1, 1]]),
    ...                   np.array([[0, 1], [1, 2], [1, 3]]))
    >>> g.degree().tolist(), g.endpoints().tolist()
    ([1, 3, 1, 1], [0, 2, 3])
    """

    nodes: np.ndarray
    edges: np.ndarray
    radius: np.ndarray | None = None

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, dtype=np.float64).reshape(-1, 2)
        self.edges = np.asarray(self.edges, dtype=np.intp).reshape(-1, 2)
        if self.radius is not None:
            self.radius = np.asarray(self.radius, dtype=np.float64).reshape(-1)
        if len(self.edges) and (self.edges.min() < 0 or self.edges.max() >= len(self.nodes)):
            raise InputError(
                f"expected edge indices in [0, {len(self.nodes)}), "
                f"got {self.edges.min()}..{self.edges.max()}"
            )

    def degree(self):
        """Edges at each node, (k,) int."""
        return np.bincount(self.edges.ravel(), minlength=len(self.nodes))

    def endpoints(self):
        """Indices of the nodes with exactly one edge (branch ends), (e,) int."""
        return np.flatnonzero(self.degree() == 1)

    def junctions(self):
        """Indices of the nodes with three or more edges, (j,) int."""
        return np.flatnonzero(self.degree() >= 3)

    def adjacency(self):
        """Neighbours of every node: a list of k int arrays."""
        if not len(self.nodes):
            return []
        order = np.argsort(np.concatenate([self.edges[:, 0], self.edges[:, 1]]), kind="stable")
        other = np.concatenate([self.edges[:, 1], self.edges[:, 0]])[order]
        return np.split(other, np.cumsum(self.degree())[:-1])

    def edge_lengths(self):
        """Euclidean length of each edge, (m,) float."""
        return np.linalg.norm(self.nodes[self.edges[:, 1]] - self.nodes[self.edges[:, 0]], axis=1)

    def paths(self):
        """The graph cut into branches at ends and junctions.

        Returns
        -------
        list of (p,) int arrays
            Node indices along each branch; a branch runs between two nodes
            whose degree is not 2 (or around a cycle, first node repeated).
        """
        adjacency = self.adjacency()
        degree = self.degree()
        edge_of = {}
        for index, (a, b) in enumerate(self.edges.tolist()):
            edge_of.setdefault((a, b), index)
            edge_of.setdefault((b, a), index)
        used = np.zeros(len(self.edges), dtype=bool)
        # Walk from ends and junctions first; degree-2 starts then only find
        # the edges of closed cycles.
        starts = np.concatenate([np.flatnonzero(degree != 2), np.flatnonzero(degree == 2)])
        branches = []
        for start in starts.tolist():
            for step in adjacency[start].tolist():
                branch = [start]
                while not used[edge_of[(branch[-1], step)]]:
                    used[edge_of[(branch[-1], step)]] = True
                    branch.append(step)
                    if degree[step] != 2:
                        break
                    a, b = adjacency[step].tolist()
                    step = b if a == branch[-2] else a
                if len(branch) > 1:
                    branches.append(np.array(branch, dtype=np.intp))
        return branches

    def polylines(self):
        """Node coordinates along each branch of :meth:`paths`: list of (p, 2) float."""
        return [self.nodes[branch] for branch in self.paths()]

    def limbs(self, *, min_length=0.0):
        """Paths from each extremity to the first junction: the graph's limbs.

        Parameters
        ----------
        min_length : float
            Limbs shorter than this that end at a junction are spurs: they are
            dropped and the graph is walked again without them (so a spur
            does not cut a real limb short); short paths that end nowhere
            are specks and are left out.

        Returns
        -------
        list of (j,) int
            Node indices of each limb, from the extremity (degree 1) inwards,
            not including the junction it ends at; in the order of their
            extremities.

        Examples
        --------
        >>> g = SkeletonGraph(np.array([[0.0, 0], [1, 0], [2, 0], [1, 1]]),
        ...                   np.array([[0, 1], [1, 2], [1, 3]]))
        >>> [limb.tolist() for limb in g.limbs()]
        [[0], [2], [3]]
        """
        loops = self.edges[:, 0] == self.edges[:, 1]
        alive = np.ones(len(self.nodes), dtype=bool)
        while True:
            graph = SkeletonGraph(self.nodes, self.edges[alive[self.edges].all(axis=1) & ~loops])
            adjacency, degree = graph.adjacency(), graph.degree()
            walks = [
                _walk(adjacency, degree, start) for start in np.flatnonzero(alive & (degree == 1))
            ]
            spurs = [
                path
                for path, at_junction in walks
                if at_junction and polyline_length(self.nodes[path]) < min_length
            ]
            if not spurs:
                return [
                    path for path, _ in walks if polyline_length(self.nodes[path]) >= min_length
                ]
            for path in spurs:
                alive[path] = False

    def subgraph(self, keep):
        """The graph on the nodes where ``keep`` (k,) bool is true, reindexed."""
        keep = np.asarray(keep, dtype=bool)
        new_index = np.cumsum(keep) - 1
        inside = keep[self.edges].all(axis=1)
        return SkeletonGraph(
            self.nodes[keep],
            new_index[self.edges[inside]],
            None if self.radius is None else self.radius[keep],
        )


def scanline_medial_axis(hull, *, spacing=0.005, axis=0):
    """Scan-line medial axis of a hull, the thesis' skeleton.

    Lines of constant coordinate ``axis`` (by default column 0, the height),
    ``spacing`` apart, cut the hull into intervals; each interval's midpoint is
    a node, and nodes on consecutive lines whose intervals overlap are linked.
    Legs, arms and torso so become branches that merge at the crotch and the
    armpits.

    Parameters
    ----------
    hull : shapely Polygon or MultiPolygon
    spacing : float, optional
        Distance between scan lines, in the hull's units.
    axis : {0, 1}, optional
        Coordinate held constant along each scan line.

    Returns
    -------
    SkeletonGraph
        ``radius`` holds each interval's half-length.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> g = scanline_medial_axis(box(0.0, -0.1, 1.0, 0.1), spacing=0.1)
    >>> g.nodes[:, 1].tolist(), len(g.edges)
    ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 9)
    """
    spacing = _check_spacing(spacing)
    if axis not in (0, 1):
        raise InputError(f"expected axis 0 or 1, got {axis!r}")
    if hull.is_empty:
        return SkeletonGraph(np.zeros((0, 2)), np.zeros((0, 2), dtype=np.intp), np.zeros(0))
    bounds = np.reshape(hull.bounds, (2, 2))  # [[min0, min1], [max0, max1]]
    across = 1 - axis
    count = int(np.floor((bounds[1, axis] - bounds[0, axis]) / spacing))
    # Lines half a spacing in from the extremes: never merely tangent to the hull.
    levels = bounds[0, axis] + spacing * (np.arange(max(count, 1)) + 0.5)
    ends = np.empty((len(levels), 2, 2))
    ends[:, :, axis] = levels[:, None]
    ends[:, 0, across] = bounds[0, across] - spacing
    ends[:, 1, across] = bounds[1, across] + spacing
    cuts = shapely.intersection(shapely.linestrings(ends), hull)
    parts, line_of = shapely.get_parts(cuts, return_index=True)
    is_segment = shapely.get_type_id(parts) == shapely.GeometryType.LINESTRING
    parts, line_of = parts[is_segment], line_of[is_segment]
    coords, part_of = shapely.get_coordinates(parts, return_index=True)
    lo = np.full(len(parts), np.inf)
    hi = np.full(len(parts), -np.inf)
    np.minimum.at(lo, part_of, coords[:, across])
    np.maximum.at(hi, part_of, coords[:, across])
    line_of, lo, hi = _merge_touching(line_of, lo, hi)

    nodes = np.empty((len(lo), 2))
    nodes[:, axis] = levels[line_of]
    nodes[:, across] = 0.5 * (lo + hi)
    # Intervals are sorted by line, so each line's intervals are one slice.
    first = np.searchsorted(line_of, np.arange(len(levels) + 1))
    edges = []
    for line in range(len(levels) - 1):
        a = np.arange(first[line], first[line + 1])
        b = np.arange(first[line + 1], first[line + 2])
        overlap = (lo[a][:, None] < hi[b][None, :]) & (lo[b][None, :] < hi[a][:, None])
        i, j = np.nonzero(overlap)
        edges.append(np.column_stack([a[i], b[j]]))
    edges = np.concatenate(edges) if edges else np.zeros((0, 2), dtype=np.intp)
    return SkeletonGraph(nodes, edges, 0.5 * (hi - lo))


def voronoi_medial_axis(hull, *, spacing=0.005, prune=0.025):
    """Pruned Voronoi medial axis of a hull (the thesis' weaker alternative).

    The boundary (shells and holes) is resampled every ``spacing``; Voronoi
    edges of those samples with both ends inside the hull approximate the
    medial axis.  Terminal branches (end to junction) that reach less than
    ``prune`` beyond the inscribed circle at their junction -- spurs towards
    corners and bumps of the boundary -- are then removed, repeatedly, until
    none is left.

    Parameters
    ----------
    hull : shapely Polygon or MultiPolygon
    spacing : float, optional
        Boundary sampling step, in the hull's units.
    prune : float, optional
        Reach (branch length + radius at its end - radius at its junction)
        below which a terminal branch is cut; 0 keeps every branch.  The
        default is the thesis' hull radius: boundary detail finer than the
        alpha hull's resolution is not anatomy.

    Returns
    -------
    SkeletonGraph
        ``radius`` holds each node's distance to the sampled boundary.

    Examples
    --------
    >>> from shapely.geometry import box
    >>> g = voronoi_medial_axis(box(0.0, -0.02, 1.0, 0.02), spacing=0.01)
    >>> bool(abs(g.nodes[:, 1]).max() < 0.005)
    True
    """
    spacing = _check_spacing(spacing)
    prune = float(prune)
    if not prune >= 0:
        raise InputError(f"expected prune as a length >= 0, got {prune}")
    empty = SkeletonGraph(np.zeros((0, 2)), np.zeros((0, 2), dtype=np.intp), np.zeros(0))
    if hull.is_empty:
        return empty
    rings = shapely.get_rings(shapely.get_parts(hull))
    samples = shapely.get_coordinates(shapely.segmentize(rings, spacing))
    samples = np.unique(samples, axis=0)  # ring closing points repeat
    if len(samples) < 4:
        return empty
    diagram = Voronoi(samples)
    ridges = np.asarray(diagram.ridge_vertices, dtype=np.intp)
    ridges = ridges[(ridges >= 0).all(axis=1)]
    inside = shapely.contains_xy(hull, diagram.vertices[:, 0], diagram.vertices[:, 1])
    ridges = ridges[inside[ridges].all(axis=1)]
    radius = cKDTree(samples).query(diagram.vertices)[0]
    graph = SkeletonGraph(diagram.vertices, ridges, radius)
    graph = graph.subgraph(graph.degree() > 0)
    return _prune_spurs(graph, prune)


def _walk(adjacency, degree, start):
    """(path, ends_at_junction): follow degree-2 nodes from an extremity."""
    path, previous, current = [start], -1, start
    while True:
        following = [n for n in adjacency[current] if n != previous]
        if len(following) != 1:
            return np.array(path, dtype=np.intp), False
        previous, current = current, following[0]
        if degree[current] > 2:
            return np.array(path, dtype=np.intp), True
        path.append(current)
        if degree[current] == 1:
            return np.array(path, dtype=np.intp), False


def _prune_spurs(graph, reach):
    """Cut end-to-junction branches that reach less than ``reach`` past the junction's circle.

    A branch's reach is its length plus the radius at its end minus the
    radius at its junction: a spur towards a bump of the boundary reaches
    about the bump's height, a limb its own length.  Repeated until none is
    cut, since cutting can turn a junction into part of a longer branch.
    """
    while reach > 0:
        degree = graph.degree()
        cut = np.zeros(len(graph.nodes), dtype=bool)
        for branch in graph.paths():
            if degree[branch[0]] == 1 and degree[branch[-1]] >= 3:
                branch = branch[::-1]
            if degree[branch[0]] < 3 or degree[branch[-1]] != 1:
                continue
            length = np.linalg.norm(np.diff(graph.nodes[branch], axis=0), axis=1).sum()
            if length + graph.radius[branch[-1]] - graph.radius[branch[0]] < reach:
                cut[branch[1:]] = True  # never the junction itself
        if not cut.any():
            break
        graph = graph.subgraph(~cut)
    return graph.subgraph(graph.degree() > 0)


def _merge_touching(line_of, lo, hi):
    """Sort intervals by line and position; join ones that touch on the same line.

    GEOS may split one cut at a hull vertex lying exactly on the scan line.
    """
    order = np.lexsort((lo, line_of))
    line_of, lo, hi = line_of[order], lo[order], hi[order]
    keep = np.ones(len(lo), dtype=bool)
    for i in range(1, len(lo)):
        j = i - 1
        while not keep[j]:
            j -= 1
        if line_of[i] == line_of[j] and lo[i] <= hi[j]:
            hi[j] = max(hi[j], hi[i])
            keep[i] = False
    return line_of[keep], lo[keep], hi[keep]


def _check_spacing(spacing):
    spacing = float(spacing)
    if not (spacing > 0 and np.isfinite(spacing)):
        raise InputError(f"expected spacing > 0, got {spacing}")
    return spacing
