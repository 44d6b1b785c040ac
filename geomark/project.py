"""The coronal frame of a standing body and the thesis' normalised space.

Functions dealing with the projection of (n, 3) body points onto the coronal
plane (thesis §3.3.1): principal component analysis gives the body's height
(PC1), breadth (PC2) and depth (PC3) axes; PC1 and PC2 span the coronal plane
in which every later stage of maier2011 works.

The normalised space is defined exactly as

* column 0 (height) = ``((p - centre) . e1 - floor) / scale``,
* column 1 (lateral) = ``((p - centre) . e2) / scale``,
* depth (optional) = ``((p - centre) . e3) / scale``,

where ``centre`` is the centroid of the points, ``e1, e2, e3`` are the unit
principal axes, ``floor`` is the lowest point's PC1 coordinate and ``scale``
is the extent of the points along PC1 (the stature of a standing body). So the
feet are at height 0, the top of the head at height 1, the body's centroid at
lateral 0 and one unit is one stature along both axes (the thesis' "height
≈ 1" normalisation, which keeps the alpha radius of 0.025 meaningful for any
body size or unit).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._validation import check_points
from .errors import InputError, NotAHumanScanError


@dataclasses.dataclass(frozen=True)
class CoronalFrame:
    """Principal axes of a body and the scaling to the normalised space.

    Attributes
    ----------
    centre : (3,) float
        Centroid of the points the frame was fitted to.
    axes : (3, 3) float
        Rows ``e1`` (height, towards the head), ``e2`` (breadth, towards the
        subject's left) and ``e3`` (depth, ``e1 x e2``: towards the back in
        the CAESAR frame); a right-handed orthonormal basis.
    floor : float
        PC1 coordinate of the lowest point (relative to ``centre``).
    scale : float
        Extent of the points along PC1: one normalised unit.
    variances : (3,) float
        Variance of the points along each axis.
    """

    centre: np.ndarray
    axes: np.ndarray
    floor: float
    scale: float
    variances: np.ndarray

    def to_dict(self):
        """The frame as plain Python objects (for marker JSON)."""
        return {
            "centre": self.centre.tolist(),
            "axes": self.axes.tolist(),
            "floor": float(self.floor),
            "scale": float(self.scale),
        }


def coronal_frame(points, *, up=None, left=None):
    """Fit the coronal frame of a standing body by PCA (thesis §3.3.1).

    Parameters
    ----------
    points : (n, 3) float
        Body points; usually already in the CAESAR frame (mm).
    up : (3,) float, optional
        Direction the head points to; resolves the sign of PC1.
        Default ``(0, 0, 1)``, the CAESAR vertical.
    left : (3,) float, optional
        Direction of the subject's left; resolves the sign of PC2.
        Default ``(1, 0, 0)``, the CAESAR lateral axis.

    Returns
    -------
    CoronalFrame

    Raises
    ------
    NotAHumanScanError
        If the points are too few or have no extent.

    Examples
    --------
    >>> import numpy as np
    >>> pts = np.random.default_rng(0).normal(size=(500, 3)) * [20, 5, 100]
    >>> frame = coronal_frame(pts)
    >>> np.round(np.abs(frame.axes[0]), 1).tolist()
    [0.0, 0.0, 1.0]
    """
    points = check_points(points, dim=3, min_points=4)
    up = _direction(up, (0.0, 0.0, 1.0), "up")
    left = _direction(left, (1.0, 0.0, 0.0), "left")
    centre = points.mean(axis=0)
    centred = points - centre
    cov = centred.T @ centred / len(points)
    variances, vectors = np.linalg.eigh(cov)
    order = np.argsort(variances)[::-1]
    variances, vectors = variances[order], vectors[:, order]
    e1, e2 = vectors[:, 0], vectors[:, 1]
    # PCA axes have no sign: take the one closest to the reference direction
    if e1 @ up < 0:
        e1 = -e1
    if e2 @ left < 0:
        e2 = -e2
    e3 = np.cross(e1, e2)
    heights = centred @ e1
    floor, top = float(heights.min()), float(heights.max())
    scale = top - floor
    if not scale > 0 or not np.isfinite(scale):
        raise NotAHumanScanError(f"expected points with a height extent, got extent {scale}")
    return CoronalFrame(centre, np.stack([e1, e2, e3]), floor, scale, variances)


def to_normalised(points3d, frame, *, with_depth=False):
    """Project 3-D points into the normalised coronal space.

    Parameters
    ----------
    points3d : (n, 3) float
        Points in the frame's input coordinates.
    frame : CoronalFrame
        From :func:`coronal_frame`.
    with_depth : bool
        Also return the normalised depth (PC3) as a third column.

    Returns
    -------
    (n, 2) float, or (n, 3) float with depth
        Column 0 height (0 at the floor, 1 at the top), column 1 lateral
        (+ = subject's left), column 2 depth when asked.
    """
    points3d = check_points(points3d, dim=3, min_points=0)
    local = (points3d - frame.centre) @ frame.axes.T
    local[:, 0] -= frame.floor
    local /= frame.scale
    return local if with_depth else local[:, :2]


def from_normalised(points2d, frame, depth=None):
    """Exact inverse of :func:`to_normalised`.

    Parameters
    ----------
    points2d : (n, 2) float
        Normalised height and lateral coordinates.
    frame : CoronalFrame
        The frame the points were normalised with.
    depth : float or (n,) float, optional
        Normalised depth of each point; 0 (the centroid's coronal plane) when
        not given.

    Returns
    -------
    (n, 3) float
        Points in the frame's input coordinates.
    """
    points2d = check_points(points2d, dim=2, min_points=0)
    depth = np.zeros(len(points2d)) if depth is None else np.asarray(depth, dtype=np.float64)
    depth = np.broadcast_to(depth, (len(points2d),))
    local = np.column_stack(
        [
            points2d[:, 0] * frame.scale + frame.floor,
            points2d[:, 1] * frame.scale,
            depth * frame.scale,
        ]
    )
    return frame.centre + local @ frame.axes


def _direction(value, default, name):
    value = np.asarray(default if value is None else value, dtype=np.float64)
    norm = np.linalg.norm(value) if value.shape == (3,) else 0.0
    if not norm > 0:
        raise InputError(f"expected {name} as a non-zero 3-vector, got {value.tolist()}")
    return value / norm
