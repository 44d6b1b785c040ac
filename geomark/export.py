"""Marker files other tools load: a single-frame C3D and an OpenSim ``.trc``.

Both hold the 13 markers of one :class:`~geomark.markers.MarkerSet` as one
frame, labelled with :data:`~geomark.markers.MARKER_NAMES`, in the marker
set's own frame and units (as the marker JSON: the scan's frame, z up for a
scan in the CAESAR frame; OpenSim models are y-up, so rotate on import there).
A marker that could not be given at all is NaN in both. C3D files are written with ezc3d (the
``export`` extra); ``.trc`` is plain text. Both are written atomically
(temporary file, then rename).

:func:`write_marker_file` picks the format by suffix: ``.json`` and ``.csv``
as :func:`geomark.io.write_markers`, ``.c3d``, ``.trc``.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

import numpy as np

from .errors import InputError, require
from .markers import MARKER_NAMES, MarkerSet

#: Suffixes :func:`write_marker_file` writes.
EXPORT_SUFFIXES = (".json", ".csv", ".c3d", ".trc")
#: The frame rate written into the single-frame files (they need one).
FRAME_RATE = 100.0


def write_marker_file(path, markers):
    """Write ``markers`` to ``path`` in the format its suffix names; returns the Path.

    Raises
    ------
    InputError
        Not a MarkerSet, an unwritable path or a suffix not in :data:`EXPORT_SUFFIXES`.
    MissingExtraError
        ``.c3d`` without ezc3d installed.
    """
    from .io import check_output_path, write_markers

    path = check_output_path(path, what="marker file", suffixes=EXPORT_SUFFIXES)
    suffix = path.suffix.lower()
    if suffix in (".json", ".csv"):
        return write_markers(path, markers)
    return (write_c3d if suffix == ".c3d" else write_trc)(path, markers)


def write_c3d(path, markers):
    """Write the 13 markers as a one-frame C3D file (needs ezc3d); returns the Path."""
    from .io import check_output_path

    markers = _check(markers)
    path = check_output_path(path, what="C3D file", suffixes=(".c3d",))
    ezc3d = require("ezc3d", "export")
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [FRAME_RATE]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(MARKER_NAMES)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [markers.units]
    points = np.ones((4, len(MARKER_NAMES), 1))
    points[:3, :, 0] = markers.to_array().T
    c3d["data"]["points"] = points
    staged = _staged(path)
    try:
        c3d.write(str(staged))
        os.replace(staged, path)
    except OSError as exc:
        raise InputError(
            f"expected to write the C3D file {path}, got {exc.strerror or exc}"
        ) from None
    finally:
        staged.unlink(missing_ok=True)
    return path


def write_trc(path, markers):
    """Write the 13 markers as a one-frame OpenSim ``.trc`` file; returns the Path."""
    from .io import _write_atomic

    markers = _check(markers)
    path = Path(path)
    n = len(MARKER_NAMES)
    rate = f"{FRAME_RATE:g}"
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
        "OrigDataStartFrame\tOrigNumFrames",
        f"{rate}\t{rate}\t1\t{n}\t{markers.units}\t{rate}\t1\t1",
        "Frame#\tTime\t" + "\t".join(f"{name}\t\t" for name in MARKER_NAMES).rstrip("\t"),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, n + 1)),
        "",
        "1\t0\t" + "\t".join(_trc_number(v) for v in markers.to_array().ravel()),
    ]
    data = ("\n".join(lines) + "\n").encode("utf-8")
    return _write_atomic(path, lambda f: f.write(data), what="TRC file")


def _check(markers):
    if not isinstance(markers, MarkerSet):
        raise InputError(f"expected a MarkerSet to write, got {type(markers).__name__}")
    return markers


def _trc_number(value):
    return repr(float(value)) if np.isfinite(value) else "NaN"


def _staged(path):
    # ezc3d writes to a file name: stage it beside the target under a hidden name
    return path.with_name(f".{path.stem}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")
