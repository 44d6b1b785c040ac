"""Simulated scanners: a CAESAR-like whole-body laser scanner and a flash LADAR.

Both cast rays at the body mesh with Open3D's ``RaycastingScene`` (the one
place outside ``io``/``preprocess`` where geomark uses Open3D: ray casting is
what a scanner simulation is) and return points in mm in the CAESAR frame.

``"wb4"`` — like the Cyberware WB4 that scanned CAESAR: four heads at 90°
around the subject (front-left, front-right, back-left, back-right) move down
together; each projects a horizontal laser stripe and records it with two
cameras, one above and one below the laser. A point is measured only where the
laser reaches the skin *and* a camera sees that spot, which leaves the gaps
real scans have: armpits, crotch, between the legs, under the chin, soles and
the top of the head (the stripe grazes it). Range noise is Gaussian along the
ray; dropouts remove random points and a few random skin patches (dark hair
and clothing return little light).

``"flash"`` — one depth camera (flash LADAR, the thesis' main future-work case) in front of
the subject at a given distance and resolution: one view, no back.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._validation import check_rng
from ..errors import InputError

#: Whole-body scanner defaults. ``step``: vertical spacing of the laser stripes
#: and ``spacing``: spacing of the samples along a stripe at the body, mm (the
#: WB4's nominal resolution is a few mm); ``radius``: heads' distance from the
#: scanner axis, mm; ``camera_offset``: the cameras' height above/below the
#: laser, mm; ``noise``: range noise sigma, mm; ``dropout``: fraction of points
#: lost at random; ``patches``: number of random dropout patches;
#: ``max_incidence``: steepest angle (degrees from the surface normal) at which
#: the stripe still returns; ``platform_offset``: mm; ``platform``: whether the
#: platform the subject stands on is in view.
WB4_DEFAULTS = {
    "step": 2.0,
    "spacing": 4.0,
    "radius": 1200.0,
    "camera_offset": 250.0,
    "noise": 1.0,
    "dropout": 0.02,
    "patches": 3,
    "max_incidence": 80.0,
    "platform": False,
    "platform_offset": None,
}

#: Flash LADAR defaults: distance from the subject (mm), pixels, field of view
#: (degrees, vertical), camera height (mm), range noise (mm).
FLASH_DEFAULTS = {
    "distance": 4000.0,
    "resolution": (256, 512),
    "fov": 32.0,
    "height": 1000.0,
    "noise": 5.0,
    "dropout": 0.01,
    "platform": False,
    "platform_offset": None,
}

#: The platform the subject stands on: top at the floor, mm (ASSUMED size).
PLATFORM_SIZE = (900.0, 900.0, 80.0)


@dataclasses.dataclass
class ScanResult:
    """A simulated scan.

    Attributes
    ----------
    points : (n, 3) float
        mm, CAESAR frame; the floor at z = 0, or at z = −platform_offset when
        the site's platform offset is applied (the scanner's own origin then
        sits that far above the platform, thesis Table 8).
    settings : dict
        Every setting used (JSON-able).
    """

    points: np.ndarray
    settings: dict


def scan_body(vertices, faces, *, scanner="wb4", rng=None, drop_regions=(), **settings):
    """Scan a body mesh.

    Parameters
    ----------
    vertices : (v, 3) float
        Mesh vertices, mm, CAESAR frame, floor at z = 0.
    faces : (f, 3) int
    scanner : {"wb4", "flash"}
    rng : int or numpy.random.Generator, optional
    drop_regions : sequence of ((3,) float, float)
        Spheres (centre, radius in mm) whose points are removed: missing data
        such as a hand held in shadow.
    **settings
        Overrides of :data:`WB4_DEFAULTS` or :data:`FLASH_DEFAULTS`.

    Returns
    -------
    ScanResult
    """
    defaults = {"wb4": WB4_DEFAULTS, "flash": FLASH_DEFAULTS}.get(scanner)
    if defaults is None:
        raise InputError(f"expected scanner 'wb4' or 'flash', got {scanner!r}")
    unknown = set(settings) - set(defaults)
    if unknown:
        raise InputError(
            f"expected {scanner} settings from {sorted(defaults)}, got {sorted(unknown)}"
        )
    config = {**defaults, **settings}
    rng = check_rng(rng)
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(
            f"expected (v, 3) vertices and (f, 3) faces, got {vertices.shape} and {faces.shape}"
        )
    meshes = [(vertices, faces)]
    if config["platform"]:
        meshes.append(_platform_mesh(vertices))
    scene = _Scene(meshes)
    if scanner == "wb4":
        points = _scan_wb4(scene, vertices, config, rng)
    else:
        points = _scan_flash(scene, vertices, config, rng)
    for centre, radius in drop_regions:
        points = points[np.linalg.norm(points - np.asarray(centre, float), axis=1) > radius]
    if config["platform_offset"]:
        points = points - np.array([0.0, 0.0, float(config["platform_offset"])])
    if "resolution" in config:
        config["resolution"] = [int(v) for v in config["resolution"]]
    config["scanner"] = scanner
    config["drop_regions"] = [
        {"centre": [float(c) for c in centre], "radius": float(radius)}
        for centre, radius in drop_regions
    ]
    return ScanResult(points=points, settings=config)


class _Scene:
    """Open3D ray casting over one or more triangle meshes (mm)."""

    def __init__(self, meshes):
        import open3d as o3d

        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        for vertices, faces in meshes:
            self.scene.add_triangles(
                o3d.core.Tensor(vertices.astype(np.float32)),
                o3d.core.Tensor(faces.astype(np.uint32)),
            )

    def cast(self, origins, directions):
        """Distances (inf on a miss) and unit normals of the first hits."""
        rays = np.hstack([origins, directions]).astype(np.float32)
        out = self.scene.cast_rays(self._o3d.core.Tensor(rays))
        return out["t_hit"].numpy().astype(np.float64), out["primitive_normals"].numpy()

    def visible_from(self, eyes, points, *, tolerance=3.0):
        """(n,) bool: whether each point is the first surface seen from its eye."""
        direction = points - eyes
        distance = np.linalg.norm(direction, axis=1)
        t_hit, _ = self.cast(np.broadcast_to(eyes, points.shape), direction / distance[:, None])
        return t_hit > distance - tolerance


def _scan_wb4(scene, vertices, config, rng):
    top = vertices[:, 2].max() + 30.0
    bottom = -PLATFORM_SIZE[2] if config["platform"] else 0.0
    centre = 0.5 * (vertices[:, :2].min(0) + vertices[:, :2].max(0))
    radius = config["radius"]
    # Fan half-angle covering the widest part of the body (arms out) from a head.
    half_width = np.max(np.linalg.norm(vertices[:, :2] - centre, axis=1)) + 50.0
    half_angle = np.arctan2(half_width, radius - half_width)
    n_fan = int(np.ceil(2 * half_angle * (radius - 0.5 * half_width) / config["spacing"]))
    fan = np.linspace(-half_angle, half_angle, n_fan)
    heights = np.arange(top, bottom, -config["step"])
    chunks = []
    for azimuth in np.radians([45.0, 135.0, 225.0, 315.0]):
        # Jitter the stripes a little per head (heads are not in lockstep).
        z = heights - rng.uniform(0, config["step"])
        head_xy = centre + radius * np.array([np.cos(azimuth), np.sin(azimuth)])
        angles = azimuth + np.pi + fan
        directions = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], 1)
        origins = (
            np.column_stack([np.repeat(head_xy[None], len(z), 0), z])[:, None, :]
            .repeat(n_fan, 1)
            .reshape(-1, 3)
        )
        dirs = np.broadcast_to(directions[None], (len(z), n_fan, 3)).reshape(-1, 3)
        t_hit, normals = scene.cast(origins, dirs)
        hit = np.isfinite(t_hit)
        origins, dirs, t_hit, normals = origins[hit], dirs[hit], t_hit[hit], normals[hit]
        cosine = np.abs(np.sum(normals * dirs, axis=1))
        keep = cosine > np.cos(np.radians(config["max_incidence"]))
        origins, dirs, t_hit = origins[keep], dirs[keep], t_hit[keep]
        points = origins + t_hit[:, None] * dirs
        # Triangulation: a camera above or below the laser must see the stripe.
        seen = np.zeros(len(points), dtype=bool)
        # Each stripe's cameras move with its head.
        for dz in (config["camera_offset"], -config["camera_offset"]):
            seen |= scene.visible_from(origins + np.array([0.0, 0.0, dz]), points)
        t_noisy = t_hit[seen] + rng.normal(0.0, config["noise"], seen.sum())
        chunks.append(origins[seen] + t_noisy[:, None] * dirs[seen])
    points = np.concatenate(chunks)
    return _dropouts(points, config, rng)


def _scan_flash(scene, vertices, config, rng):
    rows, cols = config["resolution"]
    distance = config["distance"]
    centre = 0.5 * (vertices[:, :2].min(0) + vertices[:, :2].max(0))
    eye = np.array([centre[0], centre[1] - distance, config["height"]])
    half = np.radians(config["fov"]) / 2
    aspect = cols / rows
    v = np.tan(half) * np.linspace(1, -1, rows)
    u = np.tan(half) * aspect * np.linspace(-1, 1, cols)
    uu, vv = np.meshgrid(u, v)
    # Camera looks along +y (towards the subject's front); image up is +z.
    look = np.array([0.0, 1.0, 0.0])
    # Tilt the camera so the image is centred on the body's mid-height.
    tilt = np.arctan2(vertices[:, 2].max() / 2 - config["height"], distance)
    up = np.array([0.0, -np.sin(tilt), np.cos(tilt)])
    look = np.array([0.0, np.cos(tilt), np.sin(tilt)])
    right = np.array([1.0, 0.0, 0.0])
    dirs = look + uu.reshape(-1, 1) * right + vv.reshape(-1, 1) * up
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    origins = np.broadcast_to(eye, dirs.shape)
    t_hit, _ = scene.cast(origins, dirs)
    hit = np.isfinite(t_hit)
    t_noisy = t_hit[hit] + rng.normal(0.0, config["noise"], hit.sum())
    points = eye + t_noisy[:, None] * dirs[hit]
    config["pixel_pitch_at_subject"] = float(2 * np.tan(half) * distance / rows)
    return _dropouts(points, {**config, "patches": 0}, rng)


def _dropouts(points, config, rng):
    keep = rng.random(len(points)) >= config["dropout"]
    for _ in range(int(config.get("patches", 0))):
        centre = points[rng.integers(len(points))]
        radius = rng.uniform(15.0, 40.0)
        keep &= np.linalg.norm(points - centre, axis=1) > radius
    return points[keep]


def _platform_mesh(vertices):
    """A box whose top is the floor (z = 0) centred under the body."""
    cx, cy = 0.5 * (vertices[:, :2].min(0) + vertices[:, :2].max(0))
    sx, sy, sz = PLATFORM_SIZE
    corners = np.array(
        [
            [cx + a * sx / 2, cy + b * sy / 2, c]
            for c in (-sz, 0.0)
            for b in (-1, 1)
            for a in (-1, 1)
        ]
    )
    faces = np.array(
        [
            [0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6],
            [0, 1, 4], [1, 5, 4], [2, 6, 3], [3, 6, 7],
            [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5],
        ]
    )  # fmt: skip
    return corners, faces
