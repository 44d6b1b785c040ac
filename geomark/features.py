"""Segment-length features of thesis Table 3, from marker sets."""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .markers import MarkerSet
from .units import mm_per_unit

#: Feature names in the order of thesis Table 3 (DESIGN.md contract).
FEATURE_NAMES = (
    "left_shank",
    "right_shank",
    "left_thigh",
    "right_thigh",
    "left_lower_arm",
    "right_lower_arm",
    "left_upper_arm",
    "right_upper_arm",
    "shoulder_breadth",
    "hip_breadth",
    "hip_height",
    "height",
)

#: The marker pair whose distance is each length feature.
SEGMENTS = {
    "left_shank": ("left_ankle", "left_knee"),
    "right_shank": ("right_ankle", "right_knee"),
    "left_thigh": ("left_knee", "left_hip"),
    "right_thigh": ("right_knee", "right_hip"),
    "left_lower_arm": ("left_wrist", "left_elbow"),
    "right_lower_arm": ("right_wrist", "right_elbow"),
    "left_upper_arm": ("left_elbow", "left_shoulder"),
    "right_upper_arm": ("right_elbow", "right_shoulder"),
    "shoulder_breadth": ("left_shoulder", "right_shoulder"),
    "hip_breadth": ("left_hip", "right_hip"),
}


def segment_features(marker_sets, *, statures=None):
    """The 12 features of thesis Table 3 for each marker set.

    Parameters
    ----------
    marker_sets : MarkerSet or sequence of MarkerSet
        Markers in any of geomark's units. Heights are measured along the marker set's ``up``
        direction above its floor, both read from ``frame`` (``frame["up"]``,
        default +z, and ``frame["floor"]``, default 0 — the CAESAR frame).
    statures : sequence of float, optional
        Stature (floor to top of head) per marker set, > 0, in its units. By
        default ``frame["stature"]`` of each marker set (an estimate from
        :func:`geomark.estimate_markers` carries the stature and floor it was
        measured with).

    Returns
    -------
    (k, 12) float
        mm, whatever the marker sets' units; columns in :data:`FEATURE_NAMES`
        order. Heights, stature and floor are read in the marker set's units.
    """
    if isinstance(marker_sets, MarkerSet):
        marker_sets = [marker_sets]
    marker_sets = list(marker_sets)
    strangers = sorted({type(ms).__name__ for ms in marker_sets if not isinstance(ms, MarkerSet)})
    if strangers:
        raise InputError(f"expected MarkerSet objects, got {', '.join(strangers)}")
    statures = [ms.frame.get("stature") for ms in marker_sets] if statures is None else statures
    if isinstance(statures, (str, bytes)) or not hasattr(statures, "__len__"):
        raise InputError(f"expected statures as a sequence, got {type(statures).__name__}")
    if len(statures) != len(marker_sets):
        raise InputError(
            f"expected one stature per marker set ({len(marker_sets)}), got {len(statures)}"
        )
    rows = []
    for ms, stature in zip(marker_sets, statures):
        to_mm = mm_per_unit(ms.units)
        if stature is None:
            raise InputError(
                f"expected a stature for the height feature of {ms.scan or 'a marker set'}, "
                "got none: pass statures= or set frame['stature']"
            )
        if not _is_positive(stature):
            raise InputError(
                f"expected the stature of {ms.scan or 'a marker set'} as a number > 0, "
                f"got {stature!r}"
            )
        up = np.asarray(ms.frame.get("up", (0.0, 0.0, 1.0)), dtype=np.float64)
        up = up / np.linalg.norm(up)
        floor = float(ms.frame.get("floor", 0.0))
        lengths = [np.linalg.norm(ms[a] - ms[b]) for a, b in SEGMENTS.values()]
        hip_height = np.mean([ms["left_hip"] @ up, ms["right_hip"] @ up]) - floor
        rows.append(to_mm * np.array([*lengths, hip_height, float(stature)]))
    return np.array(rows, dtype=np.float64).reshape(len(rows), len(FEATURE_NAMES))


def _is_positive(value):
    try:
        value = float(value)
    except (TypeError, ValueError):
        return False
    return value > 0 and np.isfinite(value)
