"""Preprocessing of raw scans: units, downsampling, outliers, floor, orientation.

Everything downstream works on :class:`PreparedScan.points`: millimetres in the
CAESAR frame (z up, x towards the subject's left, y towards the subject's
back) with the floor at z = 0. The :class:`Frame` found here maps results back
to the input's own frame and units. Before anything is returned the cloud
must be one whole standing person (:func:`check_whole_person`): two people,
a scan cut at the knees or at the neck are refused with a one-line
:class:`~geomark.errors.NotAHumanScanError` rather than answered with markers
on the wrong limbs. Open3D is used here and in :mod:`geomark.io` only; the
voxel thinning and the plane RANSAC are geomark's own, checked against
Open3D's in the tests and timed beside them by
``benchmarks/bench_preprocess.py``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull

from ._validation import check_points, check_rng
from .errors import InputError, NotAHumanScanError
from .units import SITE_PLATFORM_OFFSETS, STATURE_RANGE_MM, UNIT_SCALE, check_units

#: Fewer points than this cannot describe a standing body well enough.
MIN_POINTS = 1000

#: A standing body's head and neck fill at least this fraction of its height
#: above the shoulders (0.16–0.18 on every shipped sample, rotated, thinned
#: or noisy); a scan cut at the neck keeps at most ~0.06.
HEAD_FRACTION = 0.1

#: Over the feet a standing body's horizontal section covers 2.4–3.3 times the
#: area it covers through the shanks (convex hulls); a scan cut through the
#: shanks, the knees or the thighs has at most 0.86 of the area above it there.
FOOT_AREA_RATIO = 1.5

#: Pieces of a section at head or chest height holding at least this share of
#: its points and :data:`SECOND_BODY_MM` away from the largest are separate
#: bodies: an arm, a hand or stray returns hold far fewer, and two torsos
#: (~250 mm deep) or heads cannot be closer, while the tops of the two
#: shoulders of a scan cut at the shoulders are. An arm held far out (50 deg
#: from the body, the elbow bent) can hold that share at chest height: it is
#: one body with the trunk because the two are joined within a fifth of the
#: height above the section (at the shoulder), which two people are not.
SECOND_BODY_SHARE = 0.25
SECOND_BODY_MM = 300.0

#: A plane holding this share of the points is a floor (see :func:`crop_large_floor`).
FLOOR_SHARE = 0.2

#: Voxel grids of up to this many cells are counted in a dense table (8 bytes
#: a cell, 32 MiB at most) rather than by sorting the points: a body on its
#: platform spans ~1.5 million 10-mm cells.
DENSE_CELLS = 1 << 22

#: Floor kept around the body's foot print, mm: a platform-sized patch.
FLOOR_KEEP_RADIUS_MM = 500.0

#: Clouds wider than this (input units) are refused outright: a person is
#: 2.5e9 units tall in nanometres, and the squares of larger coordinates
#: overflow the principal axes.
MAX_SPAN = 1e12

#: Units a long axis outside every :data:`~geomark.units.UNIT_SCALE` reading is
#: tested in, for the message only (mm per unit).
_OTHER_UNITS = {"inches": 25.4, "feet": 304.8, "kilometres": 1e6, "micrometres": 1e-3}


@dataclasses.dataclass
class Frame:
    """A similarity transform between an input frame and the CAESAR frame.

    ``q = scale · R (p − origin)`` maps an input point ``p`` to CAESAR ``q``
    (mm); the rows of ``rotation`` are the CAESAR axes (left, back, up) written
    in input coordinates, ``origin`` is the input point that becomes the
    CAESAR origin (on the floor below the body's centre), ``scale`` is mm per
    input unit.
    """

    rotation: np.ndarray
    origin: np.ndarray
    scale: float = 1.0
    units: str = "mm"
    confidence: float = 1.0

    def to_caesar(self, points):
        """(n, 3) input points → (n, 3) CAESAR-frame mm."""
        points = np.asarray(points, dtype=np.float64)
        return self.scale * (points - self.origin) @ self.rotation.T

    def to_input(self, points):
        """(n, 3) CAESAR-frame mm → (n, 3) points in the input's frame and units."""
        points = np.asarray(points, dtype=np.float64)
        return points @ self.rotation / self.scale + self.origin

    @property
    def up(self):
        """(3,) float : the up direction in input coordinates."""
        return self.rotation[2]

    def to_dict(self):
        """JSON-ready description (the ``frame`` of the marker JSON)."""
        return {
            "rotation": self.rotation.tolist(),
            "origin": self.origin.tolist(),
            "scale_to_mm": float(self.scale),
            "units": self.units,
            "up": self.up.tolist(),
            "floor": float(self.origin @ self.up),
            "confidence": float(self.confidence),
        }


@dataclasses.dataclass
class PreparedScan:
    """A scan ready for marker estimation.

    Attributes
    ----------
    points : (n, 3) float
        mm, CAESAR frame, floor at z = 0.
    frame : Frame
        Maps ``points`` back to the input.
    confidence : float
        Confidence of the orientation found, in [0, 1].
    units : str
        The input's units (declared or detected).
    stature : float
        Floor to the highest point, mm.
    removed : dict of str to int
        Points removed by each step (``"floor"``: a large floor cropped, when
        there was one; ``"voxel"``, ``"outliers"``, ``"platform"``).
    """

    points: np.ndarray
    frame: Frame
    confidence: float
    units: str
    stature: float
    removed: dict


def prepare_scan(
    scan,
    *,
    units=None,
    remove_platform="auto",
    voxel_size=None,
    remove_outliers="density",
    orient=True,
    snap_degrees=10.0,
    rng=None,
):
    """Bring a scan to millimetres in the CAESAR frame with the floor at z = 0.

    In order: a large floor around the person is cropped to a platform-sized
    patch (:func:`crop_large_floor`), units are read, the size and shape
    checked (:func:`check_body_shape`), points thinned and outliers dropped,
    the up direction found, the platform or floor removed, the front found,
    and the result checked to be one whole person (:func:`check_whole_person`).

    Parameters
    ----------
    scan : Scan or (n, 3) float
    units : {"mm", "cm", "m"}, optional
        Declared units; by default those of the Scan, else detected from the
        body's size (a standing adult is 0.8–2.5 m tall).
    remove_platform : {"auto", "ransac", "none"} or float or str
        ``"auto"``/``"ransac"``: find a platform or floor plane by RANSAC at the
        feet and remove it (``"ransac"`` fails when there is none; ``"auto"``
        falls back to the lowest points); ``"none"``: the lowest points are the
        floor; a number: the standing surface lies at that input z (input units)
        and points below it are removed; a site name of
        :data:`SITE_PLATFORM_OFFSETS`: the standing surface is that offset below
        the input origin (CAESAR convention).
    voxel_size : float, optional
        Voxel downsampling in mm before anything else (none by default).
    remove_outliers : {"density", "statistical"} or bool
        ``"density"`` (or True): the fast voxel-neighbourhood filter
        :func:`density_outlier_mask`; ``"statistical"``: Open3D's statistical
        filter (16 neighbours, 3 σ); False: keep every point.
    orient : bool
        Find the orientation; when False the input axes are taken as CAESAR's.
    snap_degrees : float
        A found axis within this angle of an input axis is snapped to it: scanners
        write z-up data, and the body's principal axes are only a few degrees
        from vertical, so the scanner's own axes are the better estimate.
    rng : int or numpy.random.Generator, optional
        Seed for the RANSAC plane fit.

    Returns
    -------
    PreparedScan

    Raises
    ------
    NotAHumanScanError
        Too few points, a size or shape no standing person has, more than one
        person, or a scan without feet or without a head.
    """
    points, declared = _scan_points_and_units(scan)
    rng = check_rng(rng)
    if len(points) < MIN_POINTS:
        raise NotAHumanScanError(
            f"expected at least {MIN_POINTS} points for a body scan, got {len(points)}"
        )
    _check_extent(points)
    points, floor_removed = crop_large_floor(points, units=units or declared)
    units = check_units(units or declared or detect_units(points))
    scale = UNIT_SCALE[units]
    mm = points * scale if scale != 1.0 else points
    check_body_shape(mm)
    removed = {"floor": floor_removed} if floor_removed else {}
    keep = np.ones(len(mm), dtype=bool)
    if voxel_size:
        keep = voxel_downsample_mask(mm, voxel_size)
        removed["voxel"] = int((~keep).sum())
    if remove_outliers:
        if remove_outliers not in (True, "density", "statistical"):
            raise InputError(
                f"expected remove_outliers 'density', 'statistical' or a bool, got "
                f"{remove_outliers!r}"
            )
        filter_ = (
            statistical_outlier_mask if remove_outliers == "statistical" else density_outlier_mask
        )
        inliers = filter_(mm[keep])
        removed["outliers"] = int((~inliers).sum())
        keep[np.flatnonzero(keep)[~inliers]] = False
    mm = mm[keep]

    up, up_conf = find_up(mm) if orient else (np.array([0.0, 0.0, 1.0]), 1.0)
    up = _snap(up, snap_degrees) if orient else up
    floor, above, plane_up = find_floor(
        mm, up, remove_platform=remove_platform, scale=scale, rng=rng
    )
    if plane_up is not None and orient:
        up = _snap(plane_up, snap_degrees)
    removed["platform"] = int((~above).sum())
    mm = mm[above]
    centroid = mm.mean(axis=0)
    if orient:
        back, front_conf = find_back(mm, up, floor)
        back = _snap(back, snap_degrees)
    else:
        back, front_conf = np.array([0.0, 1.0, 0.0]), 1.0
    left = np.cross(back, up)
    left /= np.linalg.norm(left)
    back = np.cross(up, left)
    rotation = np.stack([left, back, up])
    origin_mm = centroid - (centroid @ up) * up + floor * up
    confidence = float(up_conf * front_conf)
    frame = Frame(rotation, origin_mm / scale, scale=scale, units=units, confidence=confidence)
    prepared = (mm - origin_mm) @ rotation.T
    if len(prepared) < MIN_POINTS:
        raise NotAHumanScanError(
            f"expected at least {MIN_POINTS} body points after removing the platform and "
            f"outliers, got {len(prepared)}"
        )
    # 99.99th percentile, not the maximum: a stray return surviving next to the
    # head must not add centimetres; on a dense scan this reads ~1–2 mm low.
    stature = float(np.percentile(prepared[:, 2], 99.99))
    check_whole_person(prepared, stature=stature)
    return PreparedScan(
        points=prepared,
        frame=frame,
        confidence=confidence,
        units=units,
        stature=stature,
        removed=removed,
    )


def detect_units(points):
    """``"mm"``, ``"cm"`` or ``"m"`` from the length of the body's long axis.

    Raises
    ------
    NotAHumanScanError
        When no unit makes the long axis a plausible stature (0.8–2.5 m): a
        scan in kilometres, a toy, a building.
    """
    length = _principal_extents(_every_kth(check_points(points)))[0]
    low, high = STATURE_RANGE_MM
    for units, scale in UNIT_SCALE.items():
        if low <= length * scale <= high:
            return units
    fits = [name for name, scale in _OTHER_UNITS.items() if low <= length * scale <= high]
    if fits:
        guess = f"{fits[0]}? convert to mm, cm or m"
    else:
        guess = "a part of a body?" if length * max(UNIT_SCALE.values()) < low else "a building?"
    raise NotAHumanScanError(
        f"expected a standing person 0.8–2.5 m tall in mm, cm or m, got a long axis of "
        f"{length:.4g} units ({guess})"
    )


def check_body_shape(points_mm):
    """Raise :class:`NotAHumanScanError` unless the cloud is shaped like a standing body.

    A standing adult is 0.8–2.5 m tall, clearly longer than broad (even with
    arms abducted 35° the span is under ~0.8 of the stature), and has depth
    (a plane has none).
    """
    points_mm = _every_kth(points_mm)
    length, breadth, depth = _principal_extents(points_mm)
    low, high = STATURE_RANGE_MM
    if not low <= length <= high:
        raise NotAHumanScanError(
            f"expected a standing person 800–2500 mm tall, got a long axis of {length:.0f} mm"
        )
    if depth < 0.04 * length:
        raise NotAHumanScanError(
            f"expected a body with depth, got extents {length:.0f} × {breadth:.0f} × "
            f"{depth:.0f} mm (a plane?)"
        )
    # Standard deviations, not ranges: a cube's ranges depend on which axes PCA
    # happens to pick, its spread along any axis does not.
    spread = np.sqrt(np.linalg.eigvalsh(np.cov((points_mm - points_mm.mean(axis=0)).T)))[::-1]
    if spread[1] > 0.75 * spread[0]:
        # two people side by side are as broad as a blob, and either of the
        # two long axes may be their vertical: say so when, standing on one
        # of them, the sections at head and chest height show two bodies
        axes = np.linalg.eigh(np.cov((points_mm - points_mm.mean(axis=0)).T))[1]
        for axis in axes[:, 1:].T:
            up = find_up(points_mm, axis=axis)[0]
            horizontal = np.linalg.svd(np.eye(3) - np.outer(up, up))[0][:, :2]
            _check_one_body(_by_height(np.c_[points_mm @ horizontal, points_mm @ up]))
        raise NotAHumanScanError(
            f"expected a body longer than it is broad, got extents {length:.0f} × {breadth:.0f} "
            f"× {depth:.0f} mm (a box or a blob?)"
        )


def check_whole_person(points, *, stature=None):
    """Raise :class:`NotAHumanScanError` unless a prepared cloud is one whole standing person.

    ``points`` are in the CAESAR frame (mm, z up, floor removed). Three things
    every standing body shows, measured in proportion to its own height so
    that they hold for any stature and build:

    * one body: the horizontal sections at head and chest height are one
      piece each, or pieces joined just above (two people side by side or one
      behind the other show two pieces of similar size there, not joined; a
      stray blob or a detached hand is small or elsewhere; an arm held far
      out joins the trunk at the shoulder);
    * a head: the top :data:`HEAD_FRACTION` of the height at least is
      narrower than half the upper body's greatest breadth (a scan cut at the
      neck or the shoulders reaches that breadth within centimetres of its
      top);
    * feet: the lowest section, over the feet, covers at least
      :data:`FOOT_AREA_RATIO` times the area of the section through the
      shanks (a scan cut through the legs or the torso has a lowest section
      no larger than the one above it).

    Parameters
    ----------
    points : (n, 3) float
    stature : float, optional
        Floor to the top of the head, mm; by default the 99.99th percentile of z.
    """
    points = _by_height(np.asarray(points, dtype=np.float64))
    if stature is None:
        stature = float(np.percentile(points[:, 2], 99.99))
    _check_one_body(points, stature)
    low = float(np.percentile(points[:, 2], 0.05))
    height = stature - low
    breadths = [
        (f, _breadth(_slab(points, low + f * height, 0.01 * height)))
        for f in np.arange(0.6, 0.995, 0.02)
    ]
    widest = max(b for _, b in breadths)
    shoulders, broad = max((f, b) for f, b in breadths if b > 0.5 * widest)
    if 1.0 - shoulders < HEAD_FRACTION:
        raise NotAHumanScanError(
            f"expected a head above the shoulders, got a section {broad:.0f} mm broad "
            f"{(1.0 - shoulders) * height:.0f} mm below the top (head cut off?)"
        )
    feet = _section_area(_slab(points, low + 0.0125 * height, 0.0125 * height))
    shanks = _section_area(_slab(points, low + 0.1 * height, 0.02 * height))
    if feet < FOOT_AREA_RATIO * shanks:
        raise NotAHumanScanError(
            f"expected feet on the floor, got a lowest section of {feet / 100:.0f} cm² against "
            f"{shanks / 100:.0f} cm² {0.1 * height:.0f} mm higher (legs cut off?)"
        )


def crop_large_floor(points, *, units=None):
    """Drop most of a large floor plane around a person: ``(points, n_removed)``.

    A person standing on a floor much larger than a scanner platform (a room
    scan, 3 × 3 m) holds a plane with a large share of the points; the body's
    size and shape, its principal axes and the units cannot be read until it
    is gone. When one plane holds at least :data:`FLOOR_SHARE` of the points
    and is broader than half the height of what stands on it, the floor
    points farther than :data:`FLOOR_KEEP_RADIUS_MM` from the body's foot
    print are dropped, with everything below the plane; the patch left under
    the feet is then found and removed like a platform (:func:`find_floor`).
    Otherwise ``points`` come back unchanged. Deterministic (no RANSAC): the
    plane is sought along the principal and input axes and refined by least
    squares.

    Parameters
    ----------
    points : (n, 3) float
        In the input's units.
    units : str, optional
        The input's units when known; else detected from what stands on the plane.
    """
    plane = _dominant_plane(points)
    if plane is None:
        return points, 0
    normal, offset, band = plane
    distance = points @ normal - offset
    body = distance > 3.0 * band
    if body.sum() < 0.5 * (distance < -3.0 * band).sum():
        normal, distance, body = -normal, -distance, distance < -3.0 * band
    on_plane = np.abs(distance) <= 3.0 * band
    if body.sum() < MIN_POINTS:
        return points, 0  # a plane and little else: for check_body_shape to refuse
    length = _principal_extents(_every_kth(points[body]))[0]
    inplane = _principal_extents(_every_kth(points[on_plane]))[:2]
    if on_plane.mean() < FLOOR_SHARE or inplane.min() < 0.5 * length:
        return points, 0
    if np.ptp(distance[body]) < 0.5 * length:
        # what stands on a floor rises from it by its height; a body lying
        # along the plane is a single front view's own nearly flat front
        return points, 0
    scale = UNIT_SCALE[check_units(units or detect_units(points[body]))]
    centre = points[body].mean(axis=0)
    offsets = points - centre
    radial = np.linalg.norm(offsets - np.outer(offsets @ normal, normal), axis=1)
    keep = body | (on_plane & (radial * scale <= FLOOR_KEEP_RADIUS_MM))
    return points[keep], int((~keep).sum())


def voxel_downsample_mask(points, voxel_size):
    """(n,) bool : keep one point per voxel of ``voxel_size`` (the first one seen).

    Keeping original points (rather than voxel centroids, as Open3D's
    ``voxel_down_sample`` does) leaves every kept coordinate a real
    measurement; the tests check it keeps about as many points as Open3D, and
    ``benchmarks/bench_preprocess.py`` times both (on 250 k points, faster at
    5 mm, slower at 10 mm).
    """
    keys, _ = _voxel_keys(np.asarray(points, dtype=np.float64), float(voxel_size))
    _, first = np.unique(keys, return_index=True)
    keep = np.zeros(len(keys), dtype=bool)
    keep[first] = True
    return keep


def density_outlier_mask(points, *, cell=None, min_neighbours=4):
    """(n,) bool : keep points with at least ``min_neighbours`` others near them.

    Neighbours are counted in the 3 × 3 × 3 block of ``cell``-mm voxels around
    each point's voxel: a vectorised radius-outlier filter. A body surface
    sampled like a laser scan puts several points in every voxel it crosses,
    while stray returns sit alone in empty space. By default ``cell`` is three
    times the scan's point spacing (within 10–40 mm), so a dense scan loses
    strays down to ~2 cm from the skin and a sparse one keeps its surface.
    It removes at least as many outliers as Open3D's statistical filter
    (:func:`statistical_outlier_mask`, the reference the tests compare with),
    in a fraction of the time.
    """
    points = np.asarray(points, dtype=np.float64)
    if cell is None:
        cell = float(np.clip(3.0 * point_spacing(points), 10.0, 40.0))
    cells = _compact_cells(np.floor((points - _column_min(points)) / cell)) + 1
    dims = _column_max(cells) + 2
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    occupied, count_at, per_point = _cell_counts(keys, math.prod(dims.tolist()))
    total = np.zeros(len(occupied), dtype=np.int64)
    # the padding keeps every neighbour's key in the grid: a key offset is a cell offset
    for dx, dy, dz in itertools.product((-1, 0, 1), repeat=3):
        total += count_at(occupied + (dx * dims[1] + dy) * dims[2] + dz)
    return per_point(total) - 1 >= min_neighbours


def point_spacing(points, *, cell=20.0):
    """Typical distance between neighbouring points of a surface scan, mm.

    A surface crossing a ``cell``-mm voxel holds about (cell / spacing)²
    points, so the mean count per occupied voxel gives the spacing.
    """
    keys, n_cells = _voxel_keys(np.asarray(points, dtype=np.float64), cell)
    per_cell = len(keys) / len(_cell_counts(keys, n_cells)[0])
    return cell / np.sqrt(per_cell)


def statistical_outlier_mask(points, *, n_neighbors=16, std_ratio=3.0):
    """(n,) bool : Open3D's statistical outlier filter, as a mask of kept points."""
    o3d = _open3d()
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    _, kept = cloud.remove_statistical_outlier(nb_neighbors=n_neighbors, std_ratio=std_ratio)
    mask = np.zeros(len(points), dtype=bool)
    mask[np.asarray(kept, dtype=np.int64)] = True
    return mask


def find_up(points_mm, *, axis=None):
    """Up direction of a standing body, and a confidence in [0, 1].

    The long principal axis (or ``axis``, when given) is vertical; its sign
    comes from the ends: the feet end is wide (two feet ~25 cm long, 20–40 cm
    apart), the head end a narrow cap.
    """
    points_mm = _every_kth(points_mm, 50_000)
    centred = points_mm - points_mm.mean(axis=0)
    if axis is None:
        axis = np.linalg.eigh(np.cov(centred.T))[1][:, -1]
    h = centred @ axis
    lo, hi = np.percentile(h, [0.1, 99.9])
    band = 0.04 * (hi - lo)
    bottom = _radial_spread(centred[h < lo + band], axis)
    top = _radial_spread(centred[h > hi - band], axis)
    up = axis if bottom >= top else -axis
    ratio = max(bottom, top) / max(min(bottom, top), 1e-9)
    return up, float(np.clip(ratio - 1.0, 0.0, 1.0))


def find_floor(points_mm, up, *, remove_platform="auto", scale=1.0, rng=None):
    """Floor height along ``up`` (mm), a mask of points above it, and a plane normal.

    See :func:`prepare_scan` for ``remove_platform``. The normal is ``None``
    unless a plane was fitted.
    """
    heights = points_mm @ up
    low = np.percentile(heights, 0.05)
    if isinstance(remove_platform, str) and remove_platform in SITE_PLATFORM_OFFSETS:
        remove_platform = -SITE_PLATFORM_OFFSETS[remove_platform] / scale
    if isinstance(remove_platform, (int, float)) and not isinstance(remove_platform, bool):
        floor = float(remove_platform) * scale * up[2]
        return floor, heights > floor + 5.0, None
    if remove_platform == "none":
        return float(low), heights >= low, None
    if remove_platform not in ("auto", "ransac"):
        raise InputError(
            "expected remove_platform 'auto', 'ransac', 'none', a height or a site name of "
            f"{sorted(SITE_PLATFORM_OFFSETS)}, got {remove_platform!r}"
        )
    platform = _find_platform(points_mm, heights, up, low, rng=check_rng(rng))
    if platform is None:
        if remove_platform == "ransac":
            raise NotAHumanScanError("expected a platform or floor plane at the feet, found none")
        return float(low), heights >= low, None
    normal, floor = platform
    if normal is not None:
        heights = points_mm @ normal
    # 12 mm: above the RANSAC band (8 mm) so the platform's surface noise goes too
    return floor, heights > floor + 12.0, normal


def find_back(points_mm, up, floor):
    """Direction towards the subject's back, and a confidence in [0, 1].

    The horizontal principal axis of the body is lateral (shoulders and
    abducted arms are broader than the body is deep); the depth axis is the
    other one, and its sign comes from the feet: they reach forward from the
    ankles, so the soles' centroid is in front of the shanks'.
    """
    along = points_mm @ up
    heights = along - floor
    flat = points_mm - np.outer(along, up)
    flat = flat - flat.mean(axis=0)
    cov = np.cov(flat.T)
    evals, evecs = np.linalg.eigh(cov)
    depth_axis = evecs[:, 1]  # evecs[:, 0] is ``up`` (zero variance in ``flat``)
    depth_axis = depth_axis - (depth_axis @ up) * up
    depth_axis /= np.linalg.norm(depth_axis)
    feet = flat[heights < 40.0] @ depth_axis
    shanks = flat[(heights > 150.0) & (heights < 350.0)] @ depth_axis
    if len(feet) < 20 or len(shanks) < 20:
        return depth_axis, 0.0
    forward = feet.mean() - shanks.mean()  # toes forward: along −back
    back = -depth_axis if forward > 0 else depth_axis
    return back, float(np.clip(abs(forward) / 30.0, 0.0, 1.0))


# --- helpers -----------------------------------------------------------------


def _scan_points_and_units(scan):
    from .io import Scan

    if isinstance(scan, Scan):
        return scan.points, scan.units
    return check_points(scan, name="scan points"), None


def _voxel_keys(points, size):
    """(n,) int voxel of each point, and the number of voxels of the bounding box."""
    cells = _compact_cells(np.floor((points - _column_min(points)) / size))
    dims = _column_max(cells) + 1
    return (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2], math.prod(dims.tolist())


def _compact_cells(cells):
    """(n, 3) int64 cell indices from float ones, with empty stretches shortened.

    A stray return far from the body (1e9 mm away) would make the bounding
    box's cell count overflow int64 keys. Cells are only ever compared with
    their neighbours (offsets of -1, 0, +1), so any run of empty cells along
    an axis longer than two can be cut to two without changing which cells
    neighbour which; that is done when the box is too large to key.
    """
    if float(np.prod(cells.max(axis=0) + 3.0)) < 2.0**62:
        return cells.astype(np.int64)
    columns = []
    for column in cells.T:
        values, index = np.unique(column, return_inverse=True)
        steps = np.minimum(np.diff(values), 2.0)
        columns.append(np.concatenate([[0.0], np.cumsum(steps)]).astype(np.int64)[index])
    return np.column_stack(columns)


def _cell_counts(keys, n_cells):
    """The occupied cells of ``keys`` in [0, n_cells) and two ways to read them.

    Returns ``(occupied, count_at, per_point)``: the sorted keys of the occupied
    cells; ``count_at(cell_keys)``, the points in each given cell (0 when
    empty); and ``per_point(values)``, each point's value of its occupied
    cell. On a body's grid a dense table of the cells does this in a pass
    over the points; a grid made huge by a far stray point falls back to
    sorting them.
    """
    if n_cells <= DENSE_CELLS:
        counts = np.bincount(keys, minlength=n_cells)
        occupied = np.flatnonzero(counts)

        def per_point(values):
            table = np.zeros(n_cells, dtype=np.asarray(values).dtype)
            table[occupied] = values
            return table[keys]

        return occupied, counts.__getitem__, per_point
    occupied, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)

    def count_at(cell_keys):
        at = np.minimum(np.searchsorted(occupied, cell_keys), len(occupied) - 1)
        return np.where(occupied[at] == cell_keys, counts[at], 0)

    return occupied, count_at, lambda values: np.asarray(values)[inverse]


def _column_min(points):
    """Least value of each column: per column, as numpy reduces a column many
    times faster than the rows of an (n, 3) array (the same exact minima)."""
    return np.array([points[:, k].min() for k in range(points.shape[1])])


def _column_max(points):
    """Greatest value of each column (see :func:`_column_min`)."""
    return np.array([points[:, k].max() for k in range(points.shape[1])])


def _every_kth(points, target=20_000):
    """A deterministic, evenly strided subsample of about ``target`` points.

    The size and shape checks only need robust extents and spreads, which
    20,000 points of a scan give to well under a millimetre.
    """
    return points[:: max(1, len(points) // target)]


def _principal_extents(points):
    """Robust extents (99.8 % ranges) along the principal axes, longest first."""
    centred = points - points.mean(axis=0)
    axes = np.linalg.eigh(np.cov(centred.T))[1][:, ::-1]
    coords = centred @ axes
    lo, hi = np.percentile(coords, [0.1, 99.9], axis=0)
    return hi - lo


def _radial_spread(points, axis):
    if len(points) < 3:
        return 0.0
    flat = points - np.outer(points @ axis, axis)
    return float(np.sqrt(((flat - flat.mean(axis=0)) ** 2).sum(axis=1).mean()))


def _snap(direction, degrees):
    """``direction`` replaced by the nearest ±input axis when within ``degrees``."""
    k = int(np.argmax(np.abs(direction)))
    if np.degrees(np.arccos(min(1.0, abs(direction[k])))) <= degrees:
        snapped = np.zeros(3)
        snapped[k] = np.sign(direction[k])
        return snapped
    return direction / np.linalg.norm(direction)


def _find_platform(points_mm, heights, up, low, *, rng):
    """(normal or None, top height) of a platform or floor under the feet, or None.

    Planes are peeled off the lowest 15 cm by RANSAC, one at a time. A plane
    belongs to the platform when it is a large face densely covered with
    points: a platform's top or floor (horizontal) or its side walls (vertical,
    which scanners looking from the side see best). A plane through the feet or
    shanks meets them only in thin strips, so it is sparsely covered and stops
    the search. The platform's top is the highest of its faces' tops; the
    normal is that of a horizontal face, when one was found.
    """
    remaining = np.flatnonzero(heights < low + 150.0)
    tops, top_normal = [], None
    for _ in range(4):
        if len(remaining) < 200:
            break
        model, inliers = ransac_plane(points_mm[remaining], threshold=8.0, rng=rng)
        inliers = remaining[inliers]
        normal = np.asarray(model[:3], dtype=np.float64)
        normal /= np.linalg.norm(normal)
        normal = normal if normal @ up >= 0 else -normal
        tilt = np.degrees(np.arccos(min(1.0, abs(normal @ up))))
        if not (tilt < 10.0 or tilt > 80.0) or not _is_platform_face(points_mm[inliers], normal):
            break
        if tilt < 10.0:
            tops.append(float(np.median(points_mm[inliers] @ normal)))
            top_normal = normal
        else:
            tops.append(float(np.percentile(heights[inliers], 99.0)))
        taken = np.zeros(len(points_mm), dtype=bool)
        taken[inliers] = True
        remaining = remaining[~taken[remaining]]
    if not tops:
        return None
    return top_normal, max(tops)


def ransac_plane(points, *, threshold, n_iter=300, rng=None):
    """Plane through most points by RANSAC: ``(a, b, c, d)`` with ax+by+cz+d=0, inlier indices.

    Vectorised over all candidate planes at once and seeded by ``rng``, so it
    is deterministic. Open3D's ``segment_plane``, the reference the tests
    compare with, is deterministic too once ``open3d.utility.random.seed`` is
    set (with 1 or 2 threads), finds the same platform, and takes ~11× as
    long on one core (``benchmarks/bench_preprocess.py``). The winning plane
    is refitted to its inliers by least squares.
    """
    points = np.asarray(points, dtype=np.float64)
    rng = check_rng(rng)
    triples = points[rng.integers(0, len(points), size=(n_iter, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    norms = np.linalg.norm(normals, axis=1)
    valid = norms > 1e-9
    normals, triples = normals[valid] / norms[valid, None], triples[valid]
    offsets = -np.einsum("ij,ij->i", normals, triples[:, 0])
    # candidates are scored on a sample: 4,000 points rank planes as well as
    # 40,000 do (the winner's inliers are then taken from every point)
    sample = points[rng.choice(len(points), size=min(len(points), 4000), replace=False)]
    distances = sample @ normals.T
    distances += offsets
    counts = np.count_nonzero(np.abs(distances, out=distances) < threshold, axis=0)
    best = int(np.argmax(counts))
    inliers = np.flatnonzero(np.abs(points @ normals[best] + offsets[best]) < threshold)
    centre = points[inliers].mean(axis=0)
    normal = np.linalg.svd(points[inliers] - centre, full_matrices=False)[2][-1]
    inliers = np.flatnonzero(np.abs((points - centre) @ normal) < threshold)
    return np.append(normal, -normal @ centre), inliers


def _is_platform_face(points, normal, *, min_length=400.0, cell=20.0, min_cover=0.5):
    """Whether plane inliers form a face at least ``min_length`` long, densely covered."""
    if len(points) < 100:
        return False
    centred = points - points.mean(axis=0)
    centred -= np.outer(centred @ normal, normal)
    axes = np.linalg.eigh(np.cov(centred.T))[1][:, 1:]  # the two in-plane axes
    coords = centred @ axes
    extent = coords.max(axis=0) - coords.min(axis=0)
    if extent.max() < min_length:
        return False
    # cover = occupied cells over the cells the face's convex hull spans (not
    # its bounding box, which a square face turned 45° by PCA would half fill)
    cells = np.floor((coords - coords.min(axis=0)) / cell).astype(np.int64)
    occupied = len(np.unique(cells[:, 0] * (cells[:, 1].max() + 1) + cells[:, 1]))
    spanned = ConvexHull(coords).volume / cell**2 + extent.sum() / cell
    return occupied / spanned >= min_cover


def _check_extent(points):
    """Refuse clouds no unit makes a person of, before their squares overflow the PCA."""
    span = float((_column_max(points) - _column_min(points)).max())
    if span == 0.0:
        raise NotAHumanScanError(
            f"expected a body scan, got {len(points)} points all at one position"
        )
    if not np.isfinite(span) or span > MAX_SPAN:
        raise NotAHumanScanError(
            f"expected a body scan, got a cloud {span:.3g} units across (no unit makes that "
            "a person)"
        )


def _check_one_body(points, stature=None):
    """Raise unless the sections at head and chest height are each one piece.

    ``points`` : z up, sorted by z (:func:`_by_height`).
    """
    low = float(np.percentile(points[:, 2], 0.05))
    if stature is None:
        stature = float(np.percentile(points[:, 2], 99.99))
    height = stature - low
    for name, fraction in (("head", 0.93), ("chest", 0.75)):
        section = _slab(points, low + fraction * height, 0.015 * height)
        if len(section) < 20:
            continue
        labels = connected_pieces(section[:, :2])
        sizes = np.bincount(labels)
        pieces = np.flatnonzero(sizes >= SECOND_BODY_SHARE * len(section))
        if len(pieces) < 2:
            continue
        centres = np.array([section[labels == k, :2].mean(axis=0) for k in pieces])
        apart = np.linalg.norm(centres - centres[np.argmax(sizes[pieces])], axis=1)
        if (apart >= SECOND_BODY_MM).any() and not _joined_above(
            points, low + fraction * height, 0.015 * height, labels, pieces, 0.2 * height
        ):
            raise NotAHumanScanError(
                f"expected one standing person, got {1 + int((apart >= SECOND_BODY_MM).sum())} "
                f"separate bodies {apart.max():.0f} mm apart at {name} height (two people?)"
            )


def _joined_above(points, z, half, labels, pieces, reach):
    """Whether the ``pieces`` of the section of z-sorted ``points`` within
    ``half`` of ``z`` are one body within ``reach`` above it: an arm held far
    out joins the trunk at the shoulder, a second person standing beside
    does not (not below, where two people's hanging hands may touch)."""
    lo, hi = np.searchsorted(points[:, 2], [z - half, z + reach])
    band = connected_pieces(points[lo:hi])
    # the section is the band's first len(labels) points
    return len(np.unique(band[: len(labels)][np.isin(labels, pieces)])) == 1


def _by_height(points, target=30_000):
    """An evenly strided subsample sorted by z: sections of 30,000 points of a
    body still hold hundreds of points each, and sorted ones are cut by bisection."""
    points = _every_kth(points, target)
    return points[np.argsort(points[:, 2], kind="stable")]


def _slab(points, z, half):
    """The points of z-sorted ``points`` within ``half`` of height ``z``."""
    lo, hi = np.searchsorted(points[:, 2], [z - half, z + half], side="left")
    return points[lo:hi]


def connected_pieces(points, cell=40.0):
    """Label the pieces of a cloud that do not touch, in 2-D or 3-D.

    Parameters
    ----------
    points : (n, d) float
        A section's horizontal coordinates (d = 2) or a band of the scan (d = 3), mm.
    cell : float
        Grid cell, mm: points in cells that touch at a face, an edge or a
        corner are one piece (about twice the point spacing keeps a sparse
        scan's ring whole).

    Returns
    -------
    (n,) int
        Piece of every point, 0 .. p - 1, the pieces in no particular order.
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    cells = tuple(np.floor((points - points.min(axis=0)) / cell).astype(np.int64).T)
    grid = np.zeros(tuple(c.max() + 1 for c in cells), dtype=bool)
    grid[cells] = True
    labels, _ = ndimage.label(grid, structure=np.ones((3,) * points.shape[1], dtype=bool))
    return labels[cells] - 1


def _main_pieces(xy, share=0.1):
    """The points of a section's pieces holding at least ``share`` of the largest one's."""
    if len(xy) < 20:
        return xy
    labels = connected_pieces(xy)
    sizes = np.bincount(labels)
    return xy[sizes[labels] >= share * sizes.max()]


def _breadth(section):
    """Robust (1–99 %) extent of a section's points along their principal axis, mm."""
    xy = _main_pieces(section[:, :2])
    if len(xy) < 20:
        return 0.0
    centred = xy - xy.mean(axis=0)
    axis = np.linalg.eigh(np.cov(centred.T))[1][:, -1]
    lo, hi = np.percentile(centred @ axis, [1.0, 99.0])
    return float(hi - lo)


def _section_area(section):
    """Area of the convex hull of a section's main pieces, mm² (0 when degenerate)."""
    xy = _main_pieces(section[:, :2])
    if len(xy) < 20 or np.linalg.matrix_rank(xy - xy.mean(axis=0)) < 2:
        return 0.0
    return float(ConvexHull(xy).volume)


def _dominant_plane(points):
    """(normal, offset, band) of a plane holding :data:`FLOOR_SHARE` of the points, or None.

    Each principal and input axis is tried as the normal: the densest band
    across it (5 % of the cloud's size wide, so a floor a few degrees off the
    axis falls in it), when it holds that share, is refitted by least squares
    in ever narrower bands down to ``band`` (0.4 % of the size, ~12 mm across
    a 3 m room). 10,000 points tell a fifth of a cloud from less.
    """
    sample = _every_kth(points, 10_000)
    size = float(_principal_extents(sample)[0])
    if size == 0.0:
        return None
    band = 0.004 * size
    centred = sample - sample.mean(axis=0)
    axes = np.c_[np.linalg.eigh(np.cov(centred.T))[1], np.eye(3)]
    best = None
    for normal in axes.T:
        h = sample @ normal
        counts, edges = np.histogram(h, bins=max(1, int(np.ptp(h) / (0.05 * size))))
        if counts.max() < FLOOR_SHARE * len(sample):
            continue
        offset = float(edges[np.argmax(counts)] + edges[np.argmax(counts) + 1]) / 2.0
        for width in (0.025 * size, 0.01 * size, band, band):
            near = sample[np.abs(sample @ normal - offset) <= width]
            if len(near) < 3:
                break
            centre = near.mean(axis=0)
            normal = np.linalg.eigh(np.cov((near - centre).T))[1][:, 0]
            offset = float(centre @ normal)
        share = float(np.mean(np.abs(sample @ normal - offset) <= band))
        if share >= FLOOR_SHARE and (best is None or share > best[0]):
            best = (share, normal, offset)
    return None if best is None else (best[1], best[2], band)


def _open3d():
    from .io import _open3d

    return _open3d()
