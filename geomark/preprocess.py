"""Preprocessing of raw scans: units, downsampling, outliers, floor, orientation.

Everything downstream works on :class:`PreparedScan.points`: millimetres in the
CAESAR frame (z up, x towards the subject's left, y towards the subject's
back) with the floor at z = 0. The :class:`Frame` found here maps results back
to the input's own frame and units. Open3D is used here and in :mod:`geomark.io`
only.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import ConvexHull

from ._validation import check_points, check_rng
from .errors import InputError, NotAHumanScanError

#: Millimetres per unit.
UNIT_SCALE = {"mm": 1.0, "cm": 10.0, "m": 1000.0}

#: Plausible statures of a standing adult, mm; used to detect units and reject
#: clouds that cannot be a person.
STATURE_RANGE_MM = (800.0, 2500.0)

#: Height of the standing surface below the scanner origin per CAESAR site, mm.
#: DESIGN.md quotes thesis Table 8 as ≈ 992–1000 mm; the per-site split here is
#: ASSUMED (not read from the table) and must be checked against the thesis
#: before it is relied on for real CAESAR files. geomark.synth uses the same
#: values, so synthetic scans and this option agree.
SITE_PLATFORM_OFFSETS = {"north_america": 992.0, "italy": 1000.0, "netherlands": 996.0}

#: Fewer points than this cannot describe a standing body well enough.
MIN_POINTS = 1000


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
        Points removed by each step.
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
        Too few points, or a size or shape no standing person has.
    """
    points, declared = _scan_points_and_units(scan)
    rng = check_rng(rng)
    if len(points) < MIN_POINTS:
        raise NotAHumanScanError(
            f"expected at least {MIN_POINTS} points for a body scan, got {len(points)}"
        )
    units = units or declared or detect_units(points)
    if units not in UNIT_SCALE:
        raise InputError(f"expected units 'mm', 'cm' or 'm', got {units!r}")
    scale = UNIT_SCALE[units]
    mm = points * scale
    check_body_shape(mm)
    removed = {}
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
    return PreparedScan(
        points=prepared,
        frame=frame,
        confidence=confidence,
        units=units,
        # 99.99th percentile, not the maximum: a stray return surviving next to the
        # head must not add centimetres; on a dense scan this reads ~1–2 mm low.
        stature=float(np.percentile(prepared[:, 2], 99.99)),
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
    for units, scale in UNIT_SCALE.items():
        low, high = STATURE_RANGE_MM
        if low <= length * scale <= high:
            return units
    raise NotAHumanScanError(
        f"expected a standing person 0.8–2.5 m tall in mm, cm or m, got a long axis of "
        f"{length:.4g} units (kilometres? a part of a body?)"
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
        raise NotAHumanScanError(
            f"expected a body longer than it is broad, got extents {length:.0f} × {breadth:.0f} "
            f"× {depth:.0f} mm (a box or a blob?)"
        )


def voxel_downsample_mask(points, voxel_size):
    """(n,) bool : keep one point per voxel of ``voxel_size`` (the first one seen).

    Keeping original points (rather than voxel centroids, as Open3D does)
    leaves every kept coordinate a real measurement.
    """
    keys = _voxel_keys(np.asarray(points, dtype=np.float64), float(voxel_size))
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
    points = np.asarray(points, dtype=np.float64)
    cells = np.floor((points - points.min(axis=0)) / cell).astype(np.int64) + 1
    dims = cells.max(axis=0) + 2
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    occupied, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    cell_xyz = np.stack(np.unravel_index(occupied, tuple(dims)), axis=1)
    total = np.zeros(len(occupied), dtype=np.int64)
    for offset in np.stack(np.meshgrid(*[[-1, 0, 1]] * 3, indexing="ij"), -1).reshape(-1, 3):
        neighbour = np.ravel_multi_index((cell_xyz + offset).T, tuple(dims))
        at = np.searchsorted(occupied, neighbour)
        at = np.minimum(at, len(occupied) - 1)
        total += np.where(occupied[at] == neighbour, counts[at], 0)
    return total[inverse] - 1 >= min_neighbours


def point_spacing(points, *, cell=20.0):
    """Typical distance between neighbouring points of a surface scan, mm.

    A surface crossing a ``cell``-mm voxel holds about (cell / spacing)²
    points, so the mean count per occupied voxel gives the spacing.
    """
    keys = _voxel_keys(np.asarray(points, dtype=np.float64), cell)
    per_cell = len(keys) / len(np.unique(keys))
    return cell / np.sqrt(per_cell)


def statistical_outlier_mask(points, *, n_neighbors=16, std_ratio=3.0):
    """(n,) bool : Open3D's statistical outlier filter, as a mask of kept points."""
    o3d = _open3d()
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    _, kept = cloud.remove_statistical_outlier(nb_neighbors=n_neighbors, std_ratio=std_ratio)
    mask = np.zeros(len(points), dtype=bool)
    mask[np.asarray(kept, dtype=np.int64)] = True
    return mask


def find_up(points_mm):
    """Up direction of a standing body, and a confidence in [0, 1].

    The long principal axis is vertical; its sign comes from the ends: the
    feet end is wide (two feet ~25 cm long, 20–40 cm apart), the head end a
    narrow cap.
    """
    points_mm = _every_kth(points_mm, 50_000)
    centred = points_mm - points_mm.mean(axis=0)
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
    heights = points_mm @ up - floor
    flat = points_mm - np.outer(points_mm @ up, up)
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
    cells = np.floor((points - points.min(axis=0)) / size).astype(np.int64)
    dims = cells.max(axis=0) + 1
    return (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]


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
        remaining = np.setdiff1d(remaining, inliers, assume_unique=True)
    if not tops:
        return None
    return top_normal, max(tops)


def ransac_plane(points, *, threshold, n_iter=300, rng=None):
    """Plane through most points by RANSAC: ``(a, b, c, d)`` with ax+by+cz+d=0, inlier indices.

    Vectorised over all candidate planes at once and seeded by ``rng``, so it
    is deterministic (Open3D's ``segment_plane``, the reference the tests
    compare with, runs its iterations in parallel threads and is not). The
    winning plane is refitted to its inliers by least squares.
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
    counts = (np.abs(sample @ normals.T + offsets) < threshold).sum(axis=0)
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


def _open3d():
    from .io import _open3d

    return _open3d()
