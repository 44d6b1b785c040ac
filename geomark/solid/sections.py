"""Horizontal cross-sections of a standing body's 3-D points.

The 3-D method works on the prepared scan itself (mm, CAESAR frame, floor at
z = 0), cut into horizontal slabs: in a slab every limb is a closed curve
(all-round scanners) or an arc (a single view) of points. Plain functions:

* :func:`cut_slabs` sorts the points into slabs once, which
  :func:`geomark.preprocess.connected_pieces` splits into the pieces that
  do not touch (a forearm in front of the hip is its own piece, though it
  overlaps the hip in the coronal projection);
* :func:`crease` finds where a limb pressed against the body meets it: the
  surface turns back towards the scanner there (front and back profiles);
* :func:`circle_centre` is the centre of a section's points, which, unlike
  their mean, is right when only the front half of a limb was seen.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class Slabs:
    """The points of a body, sorted into horizontal slabs.

    Attributes
    ----------
    points : (n, 3) float
        The body, mm, CAESAR frame (z up, x the subject's left, y its back).
    spacing : float
        Slab thickness, mm.
    order : (n,) int
        Point indices sorted by slab.
    starts : (k + 1,) int
        Slab ``i`` holds ``points[order[starts[i]:starts[i + 1]]]``.
    """

    points: np.ndarray
    spacing: float
    order: np.ndarray
    starts: np.ndarray

    @property
    def count(self):
        """int : number of slabs."""
        return len(self.starts) - 1

    def height(self, i):
        """float : the middle height of slab ``i``, mm."""
        return (i + 0.5) * self.spacing

    def index(self, z):
        """int : the slab holding height ``z`` (clipped to the slabs)."""
        return int(np.clip(np.floor(z / self.spacing), 0, self.count - 1))

    def take(self, i):
        """(m, 3) float : the points of slab ``i``."""
        return self.points[self.order[self.starts[i] : self.starts[i + 1]]]

    def between(self, low, high):
        """(m, 3) float : the points with ``low <= z < high``."""
        z = self.points[:, 2]
        return self.points[(z >= low) & (z < high)]


def cut_slabs(points, spacing):
    """Sort ``points`` (mm, floor at 0) into horizontal slabs ``spacing`` mm thick."""
    points = np.asarray(points, dtype=np.float64)
    slab = np.floor(np.maximum(points[:, 2], 0.0) / spacing).astype(np.int64)
    order = np.argsort(slab, kind="stable")
    starts = np.searchsorted(slab[order], np.arange(int(slab.max(initial=0)) + 2))
    return Slabs(points, float(spacing), order, starts)


def crease(
    xy, centre_x, side, *, all_round=True, bin_width=10.0, depth=8.0, limb=(40.0, 160.0)
):  # fmt: skip
    """Where a limb pressed against the body's side meets it, in one slab.

    Across a convex trunk the front surface recedes towards the sides and
    the back advances; a limb lying against the side is round too, so where
    the two meet the front is set back (and the back set in) from both: the
    crease is the bin of the outer ``limb`` widths whose front (or back) is
    furthest set back from both sides' nearest ``limb[0]`` mm. The chest's
    own dips (between the breasts, the sternum) lie further in.

    Parameters
    ----------
    xy : (m, 2) float
        The slab's points (x lateral, y towards the back), mm.
    centre_x : float
        Lateral position inside the body part the limb is pressed against.
    side : {+1, -1}
        Which way outwards is (+1: towards +x).
    all_round : bool
        Whether the back was scanned too; a single view sees only the front,
        whose furthest points are not the back.
    bin_width : float
        Lateral bins of the profiles, mm.
    depth : float
        How far the surface must be set back to count, mm.
    limb : (float, float)
        The width a limb beyond the crease may have, mm.

    Returns
    -------
    float or None
        The crease's lateral position, or None when there is none.
    """
    outward = side * (xy[:, 0] - centre_x)
    keep = outward >= 0
    if keep.sum() < 10:
        return None
    bins = np.floor(outward[keep] / bin_width).astype(np.int64)
    y = xy[keep, 1]
    front, back = group_range(bins, y)
    idx = np.flatnonzero(np.isfinite(front))
    if len(idx) < 4:
        return None
    front, back = front[idx], back[idx]
    reach = max(1, int(np.ceil(limb[0] / bin_width)))
    best, where = depth, None
    for k in range(1, len(idx) - 1):
        if not limb[0] <= (idx[-1] - idx[k]) * bin_width <= limb[1]:
            continue
        inside = (idx < idx[k]) & (idx >= idx[k] - reach)
        ahead = (idx > idx[k]) & (idx <= idx[k] + reach)
        if not inside.any() or not ahead.any():
            continue
        set_back = min(front[k] - front[ahead].min(), front[k] - front[inside].min())
        if all_round:
            set_in = min(back[ahead].max() - back[k], back[inside].max() - back[k])
            set_back = max(set_back, set_in)
        if set_back >= best:
            best, where = set_back, float(centre_x + side * (idx[k] + 0.5) * bin_width)
    return where


#: Gauss-Newton steps of the geometric circle and sphere fits.
GEOMETRIC_STEPS = 6


def group_range(groups, values):
    """Per group (keys 0 .. g - 1): the least and the greatest of its ``values``
    (inf and -inf for a group with none)."""
    count = int(groups.max()) + 1 if len(groups) else 0
    low = np.full(count, np.inf)
    high = np.full(count, -np.inf)
    np.minimum.at(low, groups, values)
    np.maximum.at(high, groups, values)
    return low, high


def group_quantile(groups, values, count, q, *, least=1):
    """Per group (keys 0 .. ``count`` - 1): the ``q`` quantile of its
    ``values`` (linear interpolation, as :func:`numpy.quantile`); nan for a
    group with fewer than ``least`` values."""
    order = np.lexsort((values, groups))
    groups, values = groups[order], values[order]
    starts = np.searchsorted(groups, np.arange(count + 1))
    sizes = np.diff(starts)
    out = np.full(count, np.nan)
    full = sizes >= max(least, 1)
    position = starts[:-1][full] + q * (sizes[full] - 1)
    below = np.floor(position).astype(int)
    above = np.minimum(below + 1, starts[1:][full] - 1)
    t = position - below
    out[full] = (1 - t) * values[below] + t * values[above]
    return out


def circle_centre(xy):
    """Centre and radius of the circle through a section's points
    (:func:`sphere_fit` in the plane); a section too flat to fit (fewer than
    5 points, or nearly on a line) falls back to the points' mean and half
    their spread.

    Returns
    -------
    (2,) float, float
    """
    xy = np.asarray(xy, dtype=np.float64)
    mean = xy.mean(axis=0) if len(xy) else np.full(2, np.nan)
    fallback = mean, float(np.ptp(xy, axis=0).max() / 2) if len(xy) else np.nan
    if len(xy) < 5:
        return fallback
    fit = sphere_fit(xy)
    if fit is None or fit[1] > 2 * float(np.ptp(xy - mean, axis=0).max()):
        return fallback
    return fit


def sphere_fit(points, iterations=GEOMETRIC_STEPS):
    """Centre and radius of the circle (2-D) or sphere (3-D) through points,
    or None when they do not make one.

    The algebraic fit (Kåsa) needs no start and finds the centre of an arc as
    well as of a whole ring, so a limb seen from one side only is centred
    too; on a short, noisy arc it is pulled towards the arc and shrinks (a
    single view's 5 mm range noise put legs and heads 13 mm forward), so it
    is only the start of a few Gauss-Newton steps on the points' distances
    to the surface (the geometric fit, whose bias is far smaller).
    """
    points = np.asarray(points, dtype=np.float64)
    mean = points.mean(axis=0)
    d = points - mean
    a = np.column_stack([2 * d, np.ones(len(d))])
    solution, *_ = np.linalg.lstsq(a, (d**2).sum(axis=1), rcond=None)
    centre = solution[:-1]
    radius2 = solution[-1] + centre @ centre
    if not np.isfinite(radius2) or radius2 <= 0:
        return None
    radius = float(np.sqrt(radius2))
    for _ in range(iterations):
        offset = d - centre
        distance = np.maximum(np.linalg.norm(offset, axis=1), 1e-9)
        jacobian = np.column_stack([-offset / distance[:, None], -np.ones(len(d))])
        residual = distance - radius
        step, *_ = np.linalg.lstsq(jacobian, -residual, rcond=None)
        if not np.all(np.isfinite(step)):
            break
        centre, radius = centre + step[:-1], radius + step[-1]
        if np.abs(step).max() < 0.01:
            break
    if not np.all(np.isfinite(centre)) or radius <= 0:
        return None
    return mean + centre, float(radius)
