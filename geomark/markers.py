"""The 13 anthropometric markers, the :class:`MarkerSet` that holds them, and
their lift from the coronal plane back to 3-D.

This module owns the marker contract of DESIGN.md: the marker names, their
order, the sides and twins of the sided markers, and the marker JSON
(``{"scan", "units", "method", "markers", "flags", "frame", "seconds"}``, and
``"uncertainty"`` when known; an
estimate's ``frame`` also holds the ``stature`` and ``floor`` it was measured
with, in its units along its ``up``).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import shapely

from .errors import InputError
from .project import from_normalised
from .units import check_units

MARKER_NAMES = (
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)

#: The two sides of the body, the subject's left first.
SIDES = ("left", "right")

#: Flags a marker may carry (free-form strings are allowed; these are the ones
#: geomark itself sets).
FLAG_INFERRED = "inferred"  # not seen: placed from the other side or neighbours
FLAG_OUTSIDE_HULL = "outside_hull"  # the 2-D estimate lies outside the alpha hull
FLAG_DEPTH_FALLBACK = "depth_fallback"  # depth not measured near the marker
FLAG_CUES_DISAGREE = "cues_disagree"  # two independent cues for the marker disagree


def side_sign(side):
    """+1 for the subject's left, -1 for the right, 0 for neither.

    The lateral axis of every geomark frame points to the subject's left.

    >>> side_sign("left"), side_sign("right"), side_sign("head")
    (1.0, -1.0, 0.0)
    """
    return {"left": 1.0, "right": -1.0}.get(side, 0.0)


def other_side(side):
    """The opposite of ``side`` ("left" or "right"); None for anything else."""
    return {"left": "right", "right": "left"}.get(side)


def twin(name):
    """The same marker on the other side; the head is its own twin.

    >>> twin("left_knee"), twin("head")
    ('right_knee', 'head')
    """
    side, _, joint = name.rpartition("_")
    other = other_side(side)
    return f"{other}_{joint}" if other else name


@dataclasses.dataclass
class MarkerSet:
    """The 13 markers of one scan.

    Parameters
    ----------
    markers : dict of str to (3,) float
        Marker positions keyed by the names in :data:`MARKER_NAMES`. A marker
        that could not be given at all is ``nan`` and flagged.
    flags : dict of str to list of str
        Per-marker flags (``inferred``, ``outside_hull``, ...).
    units : str
        Units of the coordinates, ``"mm"`` or ``"m"``.
    method : str
        Name of what produced the markers (``"maier2011"``, ``"truth"``, ...).
    scan : str
        Name of the scan (usually its file name).
    frame : dict
        How the markers relate to the scan (transform found by preprocessing).
    seconds : float
        Wall time spent producing the markers.
    uncertainty : dict of str to float
        Per-marker 68 % radius, in ``units``: the true marker lies within
        this 3-D distance of the estimate with probability about 0.68 (a
        radius in 3-D, not a per-axis sigma; :mod:`geomark.uncertainty`).
        Only the markers whose uncertainty is known; empty when none is.
    """

    markers: dict
    flags: dict = dataclasses.field(default_factory=dict)
    units: str = "mm"
    method: str = ""
    scan: str = ""
    frame: dict = dataclasses.field(default_factory=dict)
    seconds: float = 0.0
    uncertainty: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        check_units(self.units)
        if not isinstance(self.markers, dict):
            raise InputError(
                "expected markers as a mapping of name to 3 coordinates, got "
                f"{type(self.markers).__name__}"
            )
        unknown = set(self.markers) - set(MARKER_NAMES)
        if unknown:
            raise InputError(f"expected marker names from {MARKER_NAMES}, got {sorted(unknown)}")
        markers = {}
        for name in MARKER_NAMES:
            value = self.markers.get(name, (np.nan, np.nan, np.nan))
            try:
                value = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise InputError(f"expected marker {name!r} as 3 numbers, got {value!r}") from None
            if value.shape != (3,):
                raise InputError(
                    f"expected marker {name!r} as 3 coordinates, got shape {value.shape}"
                )
            markers[name] = value
        self.markers = markers
        if not isinstance(self.flags, dict):
            raise InputError(
                f"expected flags as a mapping of marker name to flags, got {self.flags!r}"
            )
        flags = {name: self.flags.get(name, ()) for name in MARKER_NAMES}
        odd = [name for name, f in flags.items() if isinstance(f, str) or not _is_strings(f)]
        if odd:
            raise InputError(
                f"expected the flags of {odd[0]!r} as a list of strings, got {flags[odd[0]]!r}"
            )
        self.flags = {name: list(f) for name, f in flags.items()}
        self.uncertainty = _check_uncertainty(self.uncertainty)

    @classmethod
    def from_array(cls, array, **kwargs):
        """Build from a (13, 3) array in :data:`MARKER_NAMES` order."""
        array = np.asarray(array, dtype=np.float64)
        if array.shape != (len(MARKER_NAMES), 3):
            raise InputError(
                f"expected a ({len(MARKER_NAMES)}, 3) marker array, got shape {array.shape}"
            )
        return cls(dict(zip(MARKER_NAMES, array)), **kwargs)

    def to_array(self):
        """(13, 3) float : the markers in :data:`MARKER_NAMES` order."""
        return np.stack([self.markers[name] for name in MARKER_NAMES])

    def __getitem__(self, name):
        return self.markers[name]

    def to_dict(self):
        """The marker JSON of DESIGN.md as plain Python objects.

        ``"uncertainty"`` is there only when some marker's is known, so the
        JSON of an estimate without it is what it was before the field.
        """
        data = {
            "scan": self.scan,
            "units": self.units,
            "method": self.method,
            "markers": {
                name: [_json_float(v) for v in self.markers[name]] for name in MARKER_NAMES
            },
            "flags": {name: list(self.flags[name]) for name in MARKER_NAMES},
            "frame": to_jsonable(self.frame),
            "seconds": float(self.seconds),
        }
        if self.uncertainty:
            data["uncertainty"] = dict(self.uncertainty)
        return data

    def to_json(self, **kwargs):
        """The marker JSON of DESIGN.md as a string."""
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_dict(cls, data):
        """Inverse of :meth:`to_dict`; raises :class:`InputError` when malformed."""
        if not isinstance(data, dict) or not isinstance(data.get("markers"), dict):
            raise InputError(
                f"expected marker JSON with a 'markers' object, got {type(data).__name__}"
                + (f" with keys {sorted(data)}" if isinstance(data, dict) else "")
            )
        missing = [name for name in MARKER_NAMES if name not in data["markers"]]
        if missing:
            raise InputError(f"expected all 13 markers in marker JSON, missing {missing}")
        # JSON has no NaN: a marker not given at all is null, which numpy reads as NaN
        markers = {name: data["markers"][name] for name in MARKER_NAMES}
        seconds = data.get("seconds", 0.0)
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float)):
            raise InputError(f"expected seconds as a number in marker JSON, got {seconds!r}")
        # absent (or null) in the JSON of estimates made before it was known
        uncertainty = data.get("uncertainty")
        frame = data.get("frame", {})
        if not isinstance(frame, dict):
            raise InputError(f"expected frame as an object in marker JSON, got {frame!r}")
        return cls(
            markers,
            flags=data.get("flags", {}),
            uncertainty={} if uncertainty is None else uncertainty,
            units=data.get("units", "mm"),
            method=data.get("method", ""),
            scan=data.get("scan", ""),
            frame=frame,
            seconds=float(seconds),
        )

    @classmethod
    def from_json(cls, text):
        """Inverse of :meth:`to_json`."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"expected marker JSON, got unparsable text ({exc})") from None
        return cls.from_dict(data)


def _check_uncertainty(uncertainty):
    """``uncertainty`` as {name: float} in :data:`MARKER_NAMES` order, or InputError."""
    if not isinstance(uncertainty, dict):
        raise InputError(
            f"expected uncertainty as a mapping of marker name to a radius, got {uncertainty!r}"
        )
    unknown = sorted(set(uncertainty) - set(MARKER_NAMES), key=str)
    if unknown:
        raise InputError(f"expected uncertainty of marker names from {MARKER_NAMES}, got {unknown}")
    out = {}
    for name in MARKER_NAMES:
        if name not in uncertainty:
            continue
        value = uncertainty[name]
        number = isinstance(value, (int, float, np.integer, np.floating))
        if isinstance(value, bool) or not number or not np.isfinite(value) or value < 0:
            raise InputError(
                f"expected the uncertainty of {name!r} as a finite radius >= 0, got {value!r}"
            )
        out[name] = float(value)
    return out


def _is_strings(values):
    try:
        return all(isinstance(v, str) for v in values)
    except TypeError:
        return False


def _json_float(value):
    # JSON has no NaN: a marker that could not be given at all is null.
    value = float(value)
    return value if np.isfinite(value) else None


def to_jsonable(value):
    """Plain JSON-ready Python objects from numpy values, arrays and containers; NaN → None."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return _json_float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def marker_depths(markers2d, points, *, radius=0.01, min_points=10, fractions=0.5):
    """Depth of 2-D markers: between the body's front and back surfaces there.

    The thesis works in the coronal plane only; geomark recovers the third
    coordinate of each marker from the 3-D points whose coronal projection
    lies within ``radius`` of the marker: the given fraction of the way from
    the front-most to the back-most of them (2nd and 98th percentiles, so a
    stray point does not move it; 0.5 is mid-way). The search widens to 2 and
    4 times ``radius`` before giving up; then the whole body section at the
    marker's height is used, and the marker is reported as a fallback.

    Parameters
    ----------
    markers2d : (m, 2) float
        Markers in a coronal space (column 0 height, column 1 lateral).
    points : (n, 3) float
        Body points in the same space with their depth as column 2.
    radius : float
        Search radius in the units of ``points``.
    min_points : int
        Fewer points than this near a marker do not measure its depth.
    fractions : float or (m,) float
        Where each marker lies from the front (0) to the back (1), in the
        direction of increasing depth.

    Returns
    -------
    depth : (m,) float
    fallback : (m,) bool
        True where the depth was not measured near the marker.
    """
    markers2d = np.asarray(markers2d, dtype=np.float64).reshape(-1, 2)
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    band_of = _height_bands(points[:, 0], radius)
    fractions = np.broadcast_to(np.asarray(fractions, dtype=np.float64), (len(markers2d),))
    depth = np.zeros(len(markers2d))
    fallback = np.zeros(len(markers2d), dtype=bool)
    for i, (height, lateral) in enumerate(markers2d):
        for r in (radius, 2 * radius, 4 * radius):
            band = band_of(height - r, height + r)
            near = band[np.hypot(points[band, 0] - height, points[band, 1] - lateral) < r]
            if len(near) >= min_points:
                break
        else:
            near, fallback[i] = band, True
        if len(near):
            front, back = np.percentile(points[near, 2], [2.0, 98.0])
            depth[i] = front + fractions[i] * (back - front)
    return depth, fallback


#: Where each marker's depth is measured, relative to the marker (normalised
#: height, lateral): at ankle height the foot reaches forward to the toes, so
#: the ankles take the depth of the shank just above the foot, under which
#: the ankle joint lies.
DEPTH_PROBES = {"ankle": (0.03, 0.0)}
#: Where each joint lies from the body's front (0) to its back (1) surface
#: at the marker (depth grows towards the back): means over 40 geomark.synth
#: calibration subjects with landmark truth (seed 123; std 0.01-0.06), in line
#: with anatomy - the hip joint centre lies well in front of the pelvis'
#: middle (0.22 of the pelvis width behind the ASIS, Bell et al., with the
#: buttocks behind), the malleoli in front of the Achilles tendon, the femoral
#: epicondyles behind the kneecap.
DEPTH_FRACTIONS = {
    "head": 0.5,
    "shoulder": 0.5,
    "elbow": 0.6,
    "wrist": 0.55,
    "hip": 0.28,
    "knee": 0.6,
    "ankle": 0.38,
}


def lift_markers(markers2d, points, frame, hull, *, radius=0.01):
    """The 13 markers in 3-D from their positions in the normalised coronal plane.

    Each marker takes its depth between the body's front and back surfaces
    (:func:`marker_depths`, at :data:`DEPTH_PROBES` and :data:`DEPTH_FRACTIONS`);
    a marker with no points near it (a missing hand) takes the depth of its
    :func:`twin` when that one was measured. The result is mapped back
    through ``frame``.

    Parameters
    ----------
    markers2d : (13, 2) float
        Markers in :data:`MARKER_NAMES` order, normalised (height, lateral).
    points : (n, 3) float
        The body's points in the same space with their normalised depth.
    frame : geomark.project.CoronalFrame
        The frame of that space.
    hull : shapely Polygon or MultiPolygon
        The body's alpha hull; markers outside it are flagged.
    radius : float
        Search radius of :func:`marker_depths`, normalised.

    Returns
    -------
    points3d : (13, 3) float
        In the input coordinates of ``frame``.
    flags : dict of str to list of str
        :data:`FLAG_OUTSIDE_HULL` and :data:`FLAG_DEPTH_FALLBACK` where they apply.
    """
    markers2d = np.asarray(markers2d, dtype=np.float64).reshape(len(MARKER_NAMES), 2)
    joints = [name.rpartition("_")[2] for name in MARKER_NAMES]
    probes = np.array([DEPTH_PROBES.get(joint, (0.0, 0.0)) for joint in joints])
    fractions = np.array([DEPTH_FRACTIONS[joint] for joint in joints])
    twins = np.array([MARKER_NAMES.index(twin(name)) for name in MARKER_NAMES])
    outside = ~shapely.contains_xy(hull, markers2d[:, 0], markers2d[:, 1])
    depth, fallback = marker_depths(markers2d + probes, points, radius=radius, fractions=fractions)
    measured_twin = fallback & ~fallback[twins]
    depth[measured_twin] = depth[twins][measured_twin]
    flags = {
        name: [flag for flag, on in ((FLAG_OUTSIDE_HULL, out), (FLAG_DEPTH_FALLBACK, fell)) if on]
        for name, out, fell in zip(MARKER_NAMES, outside, fallback)
    }
    return from_normalised(markers2d, frame, depth=depth), flags


def _height_bands(heights, radius):
    """``band(low, high)``: the indices of the ``heights`` in [low, high), in any order.

    The heights are bucketed (each bucket at least ``radius`` tall, at most
    4,096 of them) and put in bucket order by a stable radix sort of 16-bit
    keys, a fraction of the cost of sorting the heights; a band is then read
    from the few buckets it spans and filtered exactly.
    """
    if not len(heights):
        return lambda low, high: np.zeros(0, dtype=np.intp)
    lowest = heights.min()
    width = max(float(radius), np.ptp(heights) / 4096.0, np.finfo(float).tiny)
    buckets = np.floor((heights - lowest) / width).astype(np.uint16)
    order = np.argsort(buckets, kind="stable")
    starts = np.searchsorted(buckets[order], np.arange(int(buckets.max()) + 2))
    end = len(starts) - 1

    def band(low, high):
        if not low <= high:  # NaN: a marker not found is near no point
            return np.zeros(0, dtype=np.intp)
        first, last = np.clip((np.array([low, high]) - lowest) / width, -1.0, end).astype(int)
        # a bucket more on each side, as the rounded quotient may be one off
        candidates = order[starts[max(first - 1, 0)] : starts[min(last + 2, end)]]
        return candidates[(heights[candidates] >= low) & (heights[candidates] < high)]

    return band
