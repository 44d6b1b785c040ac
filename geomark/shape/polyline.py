"""Functions dealing with 2-D polylines: limbs of a skeleton, paths along an arm.

A polyline is a (j, 2) float array of vertices in order. Nothing here knows
about bodies; :mod:`geomark.label` builds its anatomy rules on these.
"""

from __future__ import annotations

import numpy as np


def polyline_length(line):
    """Total length of the polyline ``line`` (j, 2).

    >>> polyline_length([[0.0, 0.0], [3.0, 4.0], [3.0, 5.0]])
    6.0
    """
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum()) if len(line) > 1 else 0.0


def arc_lengths(line):
    """(j,) float : arc length from the first vertex to each vertex."""
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])


def point_along(line, arc, length):
    """(2,) float : the point of ``line`` at arc length ``length``.

    ``arc`` is :func:`arc_lengths` of ``line``; lengths beyond either end stay
    at that end.
    """
    return np.array([np.interp(length, arc, line[:, k]) for k in range(2)])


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


def polyline_direction(line):
    """Unit direction of the polyline's last half, or None when it has none.

    The last half only: a straight-line fit would be bent by whatever the
    other end does (the hand at the end of an arm).
    """
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    if len(line) < 2:
        return None
    direction = line[-1] - line[len(line) // 2]
    norm = np.linalg.norm(direction)
    return direction / norm if norm > 0 else None


def extend_polyline(line, length):
    """The polyline with a straight piece of ``length`` added past its end.

    The piece follows :func:`polyline_direction`.
    """
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    direction = polyline_direction(line)
    if direction is None or length <= 0:
        return line
    return np.vstack([line, line[-1] + direction * length])


def extend_to_height(line, height, *, step=0.005):
    """``line`` continued straight on, in steps, until column 0 reaches ``height``.

    Only a line that rises (its last half points more up than sideways) and
    stops below ``height`` is continued; any other comes back unchanged.
    """
    line = np.asarray(line, dtype=np.float64).reshape(-1, 2)
    direction = polyline_direction(line)
    if direction is None or direction[0] <= 0.5 or line[-1, 0] >= height:
        return line
    count = int(np.ceil((height - line[-1, 0]) / (direction[0] * step)))
    return np.vstack([line, line[-1] + np.outer(np.arange(1, count + 1) * step, direction)])
