"""Reading and writing scans, CAESAR landmark files and marker sets.

Point clouds come in as plain ``(n, 3)`` float64 arrays wrapped in a
:class:`Scan`. Every reader checks the file against itself before it returns
a point: the counts and sizes a header declares against the rows or bytes
present, the number of values on each row, a final line break. A file that
does not hold what it says raises a one-line :class:`~geomark.errors.ScanReadError`
rather than giving a cloud with points missing, invented or shifted.

PLY, ASCII and binary PCD, text columns, OBJ, OFF and STL vertices and NumPy
files are parsed here with NumPy; Open3D decompresses ``binary_compressed`` PCD
(whose LZF data carries no checksum: damage inside it cannot be seen) and
trimesh samples mesh surfaces, both behind this module (and
:mod:`geomark.preprocess`).

Rows with a NaN coordinate are how organised clouds (Kinect, PCL) mark missing
returns: the file readers drop them and count them in
``Scan.metadata["dropped_nan_rows"]``. A ±inf coordinate is an error, and so
is a file with no finite row. A :class:`Scan` built from an array stays strict.

Text columns (XYZ/PTS/TXT/CSV/ASC) may carry ``#`` or ``//`` comment lines, one
header line, a PTS point count (checked against the rows), quoted numbers and,
when the columns are separated by semicolons, decimal commas (``1,5;2,5;3,5``).
Decimal commas between whitespace (``1,5 2,5 3,5``) cannot be told from
comma-separated columns and are refused with a message saying so. A last line
without a line break must look as complete as the lines before it.

CAESAR ``.lnd`` files are checked line by line (a landmark named twice, a NaN
or absurd coordinate are errors naming the lines); a file in metres is
converted to mm and says so in ``Landmarks.notes``.

Writers go through one atomic path: a temporary file in the target's folder,
flushed to disk, then renamed over the target; a failure removes the
temporary. Targets are checked first by :func:`check_output_path`.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io as _io
import itertools
import json
import logging
import os
import re
import secrets
import stat
import struct
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ._validation import check_points, check_rng
from .errors import GeomarkError, InputError, LandmarkError, ScanReadError
from .markers import MARKER_NAMES, MarkerSet
from .units import STATURE_RANGE_MM, UNIT_SCALE, check_units

#: Suffixes read as point clouds (PLY clouds or meshes' vertices, PCD).
CLOUD_SUFFIXES = (".ply", ".pcd")
#: Suffixes read as text columns by :func:`read_xyz`.
TEXT_SUFFIXES = (".xyz", ".pts", ".txt", ".csv", ".asc")
#: Suffixes read as meshes (their vertices, or samples of their surface).
MESH_SUFFIXES = (".obj", ".off", ".stl")
NUMPY_SUFFIXES = (".npy", ".npz")
SCAN_SUFFIXES = CLOUD_SUFFIXES + TEXT_SUFFIXES + MESH_SUFFIXES + NUMPY_SUFFIXES


@dataclasses.dataclass
class Scan:
    """A point cloud as read from a file.

    Attributes
    ----------
    points : (n, 3) float
        Coordinates in the file's own frame and units.
    name : str
        The file name (or a caller-given name).
    units : str or None
        ``"mm"``, ``"m"`` or ``"cm"`` when declared; ``None`` lets
        :mod:`geomark.preprocess` detect them from the body's size.
    metadata : dict
        What the reader learnt on the way (format, path, declared counts,
        ``dropped_nan_rows``...).
    """

    points: np.ndarray
    name: str = ""
    units: str | None = None
    metadata: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        self.points = check_points(self.points, name="scan points")

    def __len__(self):
        return len(self.points)


def read_scan(path, *, units=None, sample_surface=None, rng=None):
    """Read a point cloud (or the vertices of a mesh) from ``path``.

    Parameters
    ----------
    path : str or Path
        PLY (ascii or binary), PCD (ascii, binary, binary_compressed),
        XYZ/PTS/TXT/CSV/ASC, NPY/NPZ, OBJ/OFF/STL.
    units : {"mm", "m", "cm"}, optional
        Declare the units; by default they are detected later from the size.
    sample_surface : int, optional
        For a mesh, sample this many points uniformly on its surface instead of
        taking its vertices.
    rng : int or numpy.random.Generator, optional
        Seed of the surface sampling.

    Returns
    -------
    Scan
        ``metadata["dropped_nan_rows"]`` counts the rows with a NaN
        coordinate (missing returns) left out.

    Raises
    ------
    ScanReadError
        Missing file, a directory, empty, truncated, inconsistent with its own
        header, unparsable, ±inf coordinates or no finite point.
    """
    path = _input_path(path, what="scan file", error=ScanReadError)
    check_units(units, allow_none=True)
    suffix = path.suffix.lower()
    metadata = {"path": str(path), "format": suffix.lstrip(".")}
    if suffix not in SCAN_SUFFIXES:
        raise ScanReadError(
            f"expected a scan with suffix {', '.join(SCAN_SUFFIXES)}, got {suffix or 'none'!r}: "
            f"{path}"
        )
    if suffix in TEXT_SUFFIXES:
        points = read_xyz(path)
    elif suffix in NUMPY_SUFFIXES:
        points = _read_numpy(path)
    else:
        readers = {".ply": _read_ply, ".pcd": _read_pcd, ".obj": _read_obj, ".off": _read_off}
        points, info = readers.get(suffix, _read_stl)(path)
        metadata.update(info)
    if sample_surface is not None:
        if suffix not in (".ply", *MESH_SUFFIXES):
            raise InputError(
                f"expected a mesh (PLY, OBJ, OFF, STL) to sample the surface of, got {path}"
            )
        points = _sample_mesh(path, sample_surface, rng)  # the file is checked above
        metadata["sampled"] = sample_surface
    points, metadata["dropped_nan_rows"] = _drop_nan_rows(points, path)
    return Scan(points, name=path.name, units=units, metadata=metadata)


def read_xyz(path):
    """(n, 3) float : the first three columns of a text point file.

    Columns are separated by whitespace, commas or semicolons (then decimal
    commas are read too); ``#`` and ``//`` lines are comments; one header line
    (a first field that is not a number) is skipped; a line holding one integer
    before the rows is a PTS point count and must match them. Rows with NaN
    are returned as they are (:func:`read_scan` drops them).

    Raises
    ------
    ScanReadError
        No rows, rows of different lengths, fewer than three numbers, a count
        that does not match, decimal commas between whitespace, or a last line
        that looks cut short.
    """
    path = _input_path(path, what="text point file", error=ScanReadError)
    source = str(path)
    text = _decode_text(_read_bytes(path, ScanReadError), source, "point file", ScanReadError)
    lines = _LINE_BREAK.split(text)
    starts = (i for i, line in enumerate(lines) if _is_data_line(line))
    first = next(starts, None)
    if first is not None and not _is_number_row(lines[first]):
        first = next(starts, None)  # after a header line
    declared = None
    if first is not None and re.fullmatch(r"\s*\d+\s*", lines[first]):
        declared = int(lines[first])  # the point count of a PTS file
        first = next(starts, None)
    if first is None:
        raise ScanReadError(f"expected rows of x y z, got no numeric rows: {path}")
    split = _row_splitter((first + 1, lines[first]), source)
    points = _load_columns(lines, first, split)
    if points is None:  # the slow way, to say which line is wrong, or with words after x y z
        rows = [(n, line) for n, line in enumerate(lines[first:], first + 1) if _is_data_line(line)]
        points = _text_columns(rows, split, source)
    if declared is not None and declared != len(points):
        raise ScanReadError(
            f"expected {declared} rows as the point count of {source} declares, got {len(points)}"
        )
    if _is_data_line(lines[-1]):  # no line break after the last row
        tail = [line for line in lines[max(first, len(lines) - 1001) :] if _is_data_line(line)]
        _check_last_row([split(line)[:3] for line in tail], (len(lines), lines[-1]), source)
    return points


def write_ply(path, points, *, binary=True, dtype=np.float32):
    """Write ``points`` (n, 3) as a PLY point cloud (binary little-endian by default).

    ``float32`` keeps a 2 m scan to 0.1 µm, at half the size of float64. The
    file is written atomically (see :func:`check_output_path` for the targets
    refused).
    """
    points = check_points(points)
    kinds = {np.dtype(np.float32): "float", np.dtype(np.float64): "double"}
    try:
        dtype = np.dtype(dtype)
        kind = kinds[dtype]
    except (TypeError, KeyError):
        raise InputError(f"expected dtype float32 or float64 for a PLY file, got {dtype}") from None
    fmt = "binary_little_endian" if binary else "ascii"
    header = (
        f"ply\nformat {fmt} 1.0\ncomment written by geomark\n"
        f"element vertex {len(points)}\n"
        f"property {kind} x\nproperty {kind} y\nproperty {kind} z\nend_header\n"
    )

    def write(f):
        f.write(header.encode("ascii"))
        if binary:
            f.write(points.astype(dtype.newbyteorder("<")).tobytes())
        else:
            np.savetxt(f, points, fmt="%.9g")

    return _write_atomic(path, write, what="PLY file")


def check_output_path(path, *, what="output", suffixes=None):
    """Check that ``path`` can take a new file before any work is done for it.

    Parameters
    ----------
    path : str or Path
    what : str
        What the file is for, named in the message ("--out", "figure"...).
    suffixes : sequence of str, optional
        Allowed suffixes (".json", ".csv"...), compared case-insensitively.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        An empty path, a directory, a missing or unwritable parent folder, an
        existing symlink, FIFO, socket or device (never replaced), or a suffix
        not in ``suffixes``.
    """
    if path is None or not isinstance(path, (str, os.PathLike)) or not str(path):
        shown = "an empty path" if path == "" else f"{type(path).__name__} {path!r}"
        raise InputError(f"expected a file path for the {what}, got {shown}")
    text = os.fspath(path)
    path = Path(path)
    if text.endswith(("/", os.sep)) or path.is_dir():
        raise InputError(f"expected a file path for the {what}, got a directory: {path}")
    if path.is_symlink():
        raise InputError(f"expected the {what} to be a regular file, got a symlink: {path}")
    if path.exists():
        kind = _special_file_kind(path.stat().st_mode)
        if kind:
            raise InputError(f"expected the {what} to be a regular file, got {kind}: {path}")
    if suffixes is not None:
        allowed = [s.lower() for s in suffixes]
        if path.suffix.lower() not in allowed:
            raise InputError(
                f"expected the {what} to end in {', '.join(allowed)}, "
                f"got {path.suffix or 'no suffix'!r}: {path}"
            )
    parent = path.parent
    if not parent.is_dir():
        found = "a file" if parent.exists() else "no such folder"
        raise InputError(f"expected an existing folder for the {what}, got {found}: {parent}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"expected a writable folder for the {what}, got read-only: {parent}")
    return path


# --- CAESAR landmarks --------------------------------------------------------

#: The CAESAR landmark names, as spelled in its .lnd files, used as canonical keys.
CAESAR_LANDMARKS = (
    "Sellion", "Rt. Infraorbitale", "Lt. Infraorbitale", "Supramenton",
    "Rt. Tragion", "Rt. Gonion", "Lt. Tragion", "Lt. Gonion", "Nuchale",
    "Rt. Clavicale", "Suprasternale", "Lt. Clavicale", "Rt. Thelion/Bustpoint",
    "Lt. Thelion/Bustpoint", "Substernale", "Rt. 10th Rib", "Rt. ASIS",
    "Lt. 10th Rib", "Lt. ASIS", "Rt. Iliocristale", "Rt. Trochanterion",
    "Lt. Iliocristale", "Lt. Trochanterion", "Cervicale", "10th Rib Midspine",
    "Rt. PSIS", "Lt. PSIS", "Crotch", "Rt. Femoral Lateral Epicn",
    "Rt. Femoral Medial Epicn", "Rt. Tibiale", "Rt. Medial Malleolus",
    "Rt. Lateral Malleolus", "Rt. Sphyrion", "Rt. Calcaneous, Post.",
    "Rt. Digit II", "Rt. Metatarsal-Phal. I", "Rt. Metatarsal-Phal. V",
    "Lt. Femoral Lateral Epicn", "Lt. Femoral Medial Epicn", "Lt. Tibiale",
    "Lt. Medial Malleolus", "Lt. Lateral Malleolus", "Lt. Sphyrion",
    "Lt. Calcaneous, Post.", "Lt. Digit II", "Lt. Metatarsal-Phal. I",
    "Lt. Metatarsal-Phal. V", "Rt. Acromion", "Rt. Axilla, Ant.",
    "Rt. Radial Styloid", "Rt. Axilla, Post.", "Rt. Olecranon",
    "Rt. Humeral Lateral Epicn", "Rt. Humeral Medial Epicn", "Rt. Radiale",
    "Rt. Metacarpal-Phal. II", "Rt. Dactylion", "Rt. Ulnar Styloid",
    "Rt. Metacarpal-Phal. V", "Lt. Acromion", "Lt. Axilla, Ant.",
    "Lt. Radial Styloid", "Lt. Axilla, Post.", "Lt. Olecranon",
    "Lt. Humeral Lateral Epicn", "Lt. Humeral Medial Epicn", "Lt. Radiale",
    "Lt. Metacarpal-Phal. II", "Lt. Dactylion", "Lt. Ulnar Styloid",
    "Lt. Metacarpal-Phal. V", "Rt. Knee Crease", "Lt. Knee Crease",
)  # fmt: skip

#: The value CAESAR writes for a landmark that was not found.
MISSING_VALUE = -999

#: A landmark file is taken to be in metres when at least this many landmarks
#: span a body's size in metres (from half the shortest stature to the tallest):
#: fewer landmarks may span anything.
METRE_CHECK_MIN_LANDMARKS = 10
METRE_EXTENT = (STATURE_RANGE_MM[0] / 2 / UNIT_SCALE["m"], STATURE_RANGE_MM[1] / UNIT_SCALE["m"])
#: Landmarks further than this from the origin of the scanner frame (100 m) are
#: corrupt: no scanner's volume is that large.
LANDMARK_LIMIT_MM = 1e5


@dataclasses.dataclass
class Landmarks:
    """Landmarks of one subject.

    Attributes
    ----------
    points : dict of str to (3,) float
        Landmark positions in mm, keyed by canonical CAESAR name
        (:data:`CAESAR_LANDMARKS`; unknown names are kept as written, trimmed).
        Every coordinate is finite and within :data:`LANDMARK_LIMIT_MM`.
    subject_id : str
    missing : list of str
        Landmarks the file lists as not found (id or coordinate −999).
    notes : list of str
        What the reader changed on the way, e.g. a file in metres converted
        to mm.
    """

    points: dict
    subject_id: str = ""
    missing: list = dataclasses.field(default_factory=list)
    notes: list = dataclasses.field(default_factory=list)

    def __post_init__(self):
        if not isinstance(self.points, Mapping):
            raise LandmarkError(
                "expected landmarks as a dict of name to (x, y, z), "
                f"got {type(self.points).__name__}"
            )
        points = {}
        for name, value in self.points.items():
            try:
                value = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise LandmarkError(
                    f"expected landmark {name!r} as 3 numbers, got {value!r:.60}"
                ) from None
            if value.shape != (3,):
                raise LandmarkError(
                    f"expected landmark {name!r} as 3 coordinates, got shape {value.shape}"
                )
            if not _plausible_landmark(value):
                raise LandmarkError(
                    f"expected finite coordinates within {LANDMARK_LIMIT_MM:g} mm of the origin "
                    f"for landmark {name!r}, got {value.tolist()}"
                )
            points[canonical_landmark_name(name)] = value
        self.points = points
        self.missing = [canonical_landmark_name(name) for name in self.missing]
        self.notes = list(self.notes)


def canonical_landmark_name(name):
    """The canonical CAESAR spelling of a landmark name as written in a file.

    Real files carry truncated names, missing dots, odd case and trailing spaces
    ("Rt. Femoral Lateral Epic", "rt femoral lateral epicn  "): these map to the
    canonical name when exactly one canonical name starts with them.
    """
    key = _name_key(name)
    if key in _CANONICAL_BY_KEY:
        return _CANONICAL_BY_KEY[key]
    matches = [canon for k, canon in _CANONICAL_BY_KEY.items() if k.startswith(key)]
    if len(key) >= 4 and len(matches) == 1:
        return matches[0]
    return " ".join(str(name).split())


def read_landmarks(path):
    """Read a CAESAR ``.lnd`` landmark file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Landmarks

    Raises
    ------
    LandmarkError
        When the file is missing or binary, has no ``AUX =`` ... ``END =``
        block, or a landmark line is malformed, non-finite or repeated (see
        :func:`parse_landmarks`).
    """
    path = _input_path(path, what="landmark file", error=LandmarkError)
    text = _decode_text(_read_bytes(path, LandmarkError), str(path), "landmark file", LandmarkError)
    return parse_landmarks(text, source=str(path))


def parse_landmarks(text, *, source="<text>"):
    """Parse the text of a CAESAR ``.lnd`` file (see :func:`read_landmarks`).

    A landmark named twice is an error naming both lines (the file cannot say
    which is right), and so is a NaN, infinite or absurd coordinate (beyond
    :data:`LANDMARK_LIMIT_MM`). When at least :data:`METRE_CHECK_MIN_LANDMARKS`
    landmarks span a body's size in metres (:data:`METRE_EXTENT`) rather than
    millimetres, they are converted to mm and the conversion is recorded in
    ``Landmarks.notes``.
    """
    if not isinstance(text, str):
        raise LandmarkError(f"expected the text of a landmark file, got {type(text).__name__}")
    lines = text.splitlines()
    subject_id = ""
    start = end = None
    for i, line in enumerate(lines):
        head = line.split("=")[0].strip().upper()
        if head == "SUBJECT_ID" and "=" in line:
            subject_id = line.split("=", 1)[1].strip()
        elif head == "AUX" and "=" in line and start is None:
            start = i + 1
        elif head == "END" and "=" in line and start is not None:
            end = i
            break
    if start is None or end is None:
        raise LandmarkError(
            f"expected a CAESAR landmark file with 'AUX =' and 'END =' lines, got neither "
            f"block in {source}"
        )
    points, missing, seen = {}, [], {}
    for number, line in enumerate(lines[start:end], start=start + 1):
        if not line.strip():
            continue
        fields = line.split()
        try:
            _index, _flag, ident, _value, x, y, z = (float(v) for v in fields[:7])
        except ValueError:
            raise LandmarkError(
                f"expected 'index flag id value x y z name' on line {number} of {source}, "
                f"got {line.strip()[:60]!r}"
            ) from None
        name = canonical_landmark_name(" ".join(fields[7:]))
        if not name:
            raise LandmarkError(f"expected a landmark name on line {number} of {source}")
        if name in seen:
            raise LandmarkError(
                f"expected each landmark once in {source}, got {name!r} on lines {seen[name]} "
                f"and {number}"
            )
        seen[name] = number
        if MISSING_VALUE in (ident, x, y, z):
            missing.append(name)
        elif not _plausible_landmark([x, y, z]):
            raise LandmarkError(
                f"expected finite coordinates within {LANDMARK_LIMIT_MM:g} mm of the origin on "
                f"line {number} of {source}, got {x:g} {y:g} {z:g} for {name!r}"
            )
        else:
            points[name] = np.array([x, y, z])
    points, notes = _landmarks_in_mm(points, seen, source)
    return Landmarks(points, subject_id=subject_id, missing=missing, notes=notes)


def write_landmarks(path, landmarks, *, subject_id=""):
    """Write landmarks (a :class:`Landmarks` or a name → (3,) dict) as a CAESAR .lnd file.

    Landmarks listed as missing are written with id and coordinates −999, as
    CAESAR does. The file is written atomically (see :func:`check_output_path`).
    """
    if not isinstance(landmarks, Landmarks):
        landmarks = Landmarks(landmarks, subject_id=subject_id)
    subject_id = subject_id or landmarks.subject_id
    rows = [(name, xyz, 1) for name, xyz in landmarks.points.items()]
    rows += [(name, np.full(3, MISSING_VALUE, float), MISSING_VALUE) for name in landmarks.missing]
    out = _io.StringIO()
    out.write(f"SUBJECT_ID = {subject_id}\n")
    out.write(f"STD_LAND = {len(rows)}\nAUX_LAND = 0\nAUX =\n")
    for index, (name, xyz, ident) in enumerate(rows, start=1):
        out.write(
            f"{index:3d} 0 {ident:4d} 0.0 {xyz[0]:10.3f} {xyz[1]:10.3f} {xyz[2]:10.3f} {name}\n"
        )
    out.write("END =\n")
    data = out.getvalue().encode("latin-1", errors="replace")
    return _write_atomic(path, lambda f: f.write(data), what="landmark file")


# --- marker sets -------------------------------------------------------------


def read_markers(path):
    """Read a :class:`MarkerSet` from marker JSON or CSV (by suffix).

    Raises
    ------
    InputError
        A missing or binary file, or content that is not a marker set.
    """
    path = _input_path(path, what="marker file", error=InputError)
    text = _decode_text(_read_bytes(path, InputError), str(path), "marker file", InputError)
    try:
        if path.suffix.lower() == ".csv":
            return _markers_from_csv(text, source=str(path))
        return MarkerSet.from_json(text)
    except GeomarkError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError, csv.Error) as exc:
        # malformed values inside otherwise valid JSON (a string for a list...) or CSV
        raise InputError(
            f"expected marker JSON or CSV in {path}, got {type(exc).__name__}: {exc}"
        ) from None


def write_markers(path, markers):
    """Write a :class:`MarkerSet` as marker JSON, or CSV when ``path`` ends in .csv.

    The file is written whole to a temporary file in the same folder, flushed
    to disk and renamed, so an interrupted run never leaves half a result
    behind (see :func:`check_output_path` for the targets refused).
    """
    if not isinstance(markers, MarkerSet):
        raise InputError(f"expected a MarkerSet to write, got {type(markers).__name__}")
    path = check_output_path(path, what="marker file")
    if path.suffix.lower() == ".csv":
        out = _io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["marker", "x", "y", "z", "flags"])
        for name, xyz in zip(MARKER_NAMES, markers.to_array()):
            writer.writerow([name, *(f"{v:.3f}" for v in xyz), ";".join(markers.flags[name])])
        text = out.getvalue()
    else:
        text = markers.to_json(indent=2) + "\n"
    data = text.encode("utf-8")
    return _write_atomic(path, lambda f: f.write(data), what="marker file")


def read_json(path):
    """Parse a JSON file, with a one-line :class:`InputError` when it is not JSON."""
    path = _input_path(path, what="JSON file", error=InputError)
    text = _decode_text(_read_bytes(path, InputError), str(path), "JSON file", InputError)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"expected a JSON file, got {exc.msg} at line {exc.lineno} column {exc.colno}: {path}"
        ) from None


# --- helpers: paths, bytes, text -----------------------------------------------


def _input_path(path, *, what, error):
    """``path`` as a Path to a non-empty regular file, or ``error`` saying what it is."""
    if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
        shown = "an empty path" if path == "" else f"{type(path).__name__} {path!r:.60}"
        raise error(f"expected a {what} path, got {shown}")
    path = Path(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise error(f"expected a {what}, got no such file: {path}") from None
    except OSError as exc:
        raise error(f"expected a readable {what}, got {exc.strerror or exc}: {path}") from None
    kind = _special_file_kind(info.st_mode)
    if kind:
        raise error(f"expected a {what}, got {kind}: {path}")
    if info.st_size == 0:
        raise error(f"expected a {what} with content, got an empty file: {path}")
    return path


def _read_bytes(path, error):
    try:
        return path.read_bytes()
    except OSError as exc:
        raise error(f"expected a readable file, got {exc.strerror or exc}: {path}") from None


#: Bytes that text files hold; whatever else is left in a sample marks binary data.
_TEXT_BYTES = bytes(range(32, 127)) + b"\t\n\r\f\v" + bytes(range(128, 256))
#: Line breaks of text files (Unix, Windows, old Mac); str.splitlines would also
#: split at latin-1 control characters such as NEL in comments.
_LINE_BREAK = re.compile(r"\r\n?|\n")


def _decode_text(data, source, what, error):
    """The text of a file: UTF-8 (with or without BOM) or else latin-1; binary refused."""
    sample = data[:4096]
    if b"\x00" in data or len(sample.translate(None, _TEXT_BYTES)) > len(sample) // 20:
        raise error(f"expected a text {what}, got binary data: {source}")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _special_file_kind(mode):
    """A name for a file that is not a regular one (None for a regular file)."""
    kinds = (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    )
    return next((name for test, name in kinds if test(mode)), None)


def _drop_nan_rows(points, path):
    """Points without the rows holding NaN (missing returns), and how many were dropped."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or not len(points):
        raise ScanReadError(f"expected points, got none in {path}")
    finite = np.isfinite(points).all(axis=1)
    if finite.all():
        return points, 0
    infinite = np.isinf(points).any(axis=1)
    if infinite.any():
        raise ScanReadError(
            f"expected finite coordinates in {path.name}, got {int((~finite).sum())} of "
            f"{len(points)} rows with NaN or inf, {int(infinite.sum())} of them with inf "
            "(NaN rows are dropped as missing returns; inf is refused)"
        )
    if not finite.any():
        raise ScanReadError(f"expected finite points in {path.name}, got NaN in all {len(points)}")
    return points[finite], int((~finite).sum())


def _write_atomic(path, write, *, what):
    """Write a file through ``write(binary_file)`` to a temporary, then rename it to ``path``."""
    path = check_output_path(path, what=what)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise InputError(
                f"expected to write the {what} {path}, got {exc.strerror or exc}"
            ) from None
        raise
    return path


# --- helpers: markers and landmarks ---------------------------------------------


def _markers_from_csv(text, *, source):
    rows = list(csv.DictReader(_io.StringIO(text)))
    if not rows or not {"marker", "x", "y", "z"} <= set(rows[0]):
        raise InputError(f"expected CSV columns marker,x,y,z[,flags] in {source}")
    markers, flags = {}, {}
    for row in rows:
        try:
            markers[row["marker"]] = [float(row[c]) for c in "xyz"]
        except (TypeError, ValueError):
            raise InputError(f"expected numbers for marker {row['marker']!r} in {source}") from None
        flags[row["marker"]] = [f for f in (row.get("flags") or "").split(";") if f]
    missing = [name for name in MARKER_NAMES if name not in markers]
    if missing:
        raise InputError(f"expected all 13 markers in {source}, missing {missing}")
    return MarkerSet(markers, flags=flags)


def _name_key(name):
    key = " ".join(str(name).replace(".", " ").replace(",", " ").lower().split())
    key = re.sub(r"^right ", "rt ", key)
    return re.sub(r"^left ", "lt ", key)


_CANONICAL_BY_KEY = {_name_key(name): name for name in CAESAR_LANDMARKS}


def _plausible_landmark(xyz):
    xyz = np.asarray(xyz, dtype=np.float64)
    return bool(np.isfinite(xyz).all() and (np.abs(xyz) <= LANDMARK_LIMIT_MM).all())


def _landmarks_in_mm(points, lines, source):
    """Landmarks in mm, converted from metres when they span a body in metres; the notes."""
    if len(points) < METRE_CHECK_MIN_LANDMARKS:
        return points, []
    extent = float(np.ptp(np.array(list(points.values())), axis=0).max())
    low, high = METRE_EXTENT
    if not low <= extent <= high:
        return points, []
    numbers = [lines[name] for name in points]
    note = (
        f"landmarks on lines {min(numbers)}-{max(numbers)} of {source} span {extent:.3g}, "
        "a body in metres, not mm: converted to mm"
    )
    scale = UNIT_SCALE["m"] / UNIT_SCALE["mm"]
    return {name: xyz * scale for name, xyz in points.items()}, [note]


# --- helpers: text columns -------------------------------------------------------

#: A number written with a decimal comma ("1,5").
_DECIMAL_COMMA = re.compile(r"[-+]?\d+,\d+")


def _row_splitter(first_row, source):
    """How to split the rows of a text point file into fields, judged on its first row."""
    number, line = first_row
    if ";" in line:
        return _split_semicolons
    if "," in line:
        if any(_DECIMAL_COMMA.fullmatch(token.strip("\"'")) for token in line.split()):
            raise ScanReadError(
                f"expected numbers with decimal points in {source}, got {line.strip()[:60]!r} "
                f"on line {number} (decimal commas? separate the columns with ';' to read them, "
                "or write '.')"
            )
        return _split_commas
    return str.split


def _split_semicolons(line):
    fields = line.strip().rstrip(";").split(";")
    return [field.strip().strip("\"'").replace(",", ".") for field in fields]


def _split_commas(line):
    return [field.strip().strip("\"'") for field in line.strip().rstrip(",").split(",")]


def _is_data_line(line):
    return bool(line.strip()) and not line.lstrip().startswith(("#", "//"))


def _load_columns(lines, first, split):
    """(n, 3) float of the text rows from line index ``first`` read by NumPy, or None.

    None when NumPy cannot read every field as a number (or finds rows of
    different lengths, or fewer than 3 columns): the rows are then read one by
    one, to name the line that is wrong.
    """
    options = {
        _split_commas: {"delimiter": ",", "quotechar": '"'},
        _split_semicolons: {"delimiter": ";"},
    }
    kwargs = options.get(split, {})
    rows = lines if split is not _split_semicolons else [line.replace(",", ".") for line in lines]
    try:
        table = np.loadtxt(rows, comments=("#", "//"), skiprows=first, ndmin=2, **kwargs)
    except ValueError:
        return None
    return table[:, :3] if table.shape[1] >= 3 else None


def _text_columns(rows, split, source):
    """(n, 3) float of numbered text rows split by ``split``; errors name the line."""
    fields = [split(line) for _, line in rows]
    width = len(fields[0])
    if width < 3:
        raise ScanReadError(
            f"expected rows of at least 3 numbers (x y z) in {source}, got {rows[0][1].strip()!r} "
            f"on line {rows[0][0]}"
        )
    for (number, line), row in zip(rows, fields):
        if len(row) != width:
            raise ScanReadError(
                f"expected rows of {width} fields as on line {rows[0][0]} of {source}, got "
                f"{len(row)} on line {number}: {line.strip()[:60]!r}"
            )
    return _text_floats([row[:3] for row in fields], rows, "rows of numbers (x y z ...)", source)


def _is_number_row(line):
    first = re.split(r"[\s,;]+", line.strip())[0].strip("\"'")
    return _all_numbers([first.replace(",", ".")])


def _all_numbers(fields):
    try:
        np.array(fields, dtype=np.float64)
    except ValueError:
        return False
    return True


def _text_floats(columns, rows, expected, source):
    """(n, 3) float from text fields; the first row that is not numbers named in the error."""
    try:
        return np.array(columns, dtype=np.float64)
    except ValueError:
        number, line = next(row for row, fields in zip(rows, columns) if not _all_numbers(fields))
        raise ScanReadError(
            f"expected {expected} in {source}, got {line.strip()[:60]!r} on line {number}"
        ) from None


def _check_last_row(columns, row, source):
    """Refuse a last row (without a line break) written with fewer digits than the rows before.

    A file cut short in its last number still parses; a line break after the
    row, or as many decimals and exponent digits as its column has elsewhere
    (as the other numbers of the row, in a file of one row), shows the number
    was written whole.
    """
    others, last = columns[-1001:-1], columns[-1]
    for column, token in enumerate(last):
        shapes = [_token_shape(t) for t in [fields[column] for fields in others] or last]
        decimals, exponent = _token_shape(token)
        if decimals < max(s[0] for s in shapes) or exponent < max(s[1] for s in shapes):
            raise ScanReadError(
                f"expected a complete last line in {source}, got {row[1].strip()[:60]!r} on line "
                f"{row[0]} with fewer digits than the lines before and no line break after it "
                "(truncated file? end it with a line break if it is complete)"
            )


def _token_shape(token):
    """(digits after the decimal point, digits of the exponent) as written; −1 when absent."""
    mantissa, _, exponent = token.lower().partition("e")
    decimals = len(mantissa) - mantissa.index(".") - 1 if "." in mantissa else -1
    return decimals, len(exponent.lstrip("+-")) if exponent else -1


def _ascii_rows(text, first_number, source):
    """Non-blank lines of the data of a counted ASCII format, and their line numbers.

    PLY, PCD and OFF writers end every line; a last line without a break is a
    file cut short, whose last number may still parse.
    """
    end = text.rstrip(" \t")
    if end and not end.endswith(("\n", "\r")):
        last = _LINE_BREAK.split(end)[-1]
        raise ScanReadError(
            f"expected the data of {source} to end with a line break, got a last line "
            f"{last.strip()[:60]!r} without one (truncated file?)"
        )
    lines = _LINE_BREAK.split(text)
    keep = [bool(line.strip()) for line in lines]
    return list(itertools.compress(lines, keep)), np.flatnonzero(keep) + first_number


def _parse_table(lines, numbers, width, source, what):
    """(len(lines), width) float of text lines, each of exactly ``width`` numbers.

    ``numbers`` are the lines' numbers in the file, for the message naming a
    wrong one.
    """
    try:
        table = np.loadtxt(lines, dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        table = None
    if table is not None and table.shape[1] == width:
        return table
    for number, line in zip(numbers, lines):
        fields = line.split()
        if len(fields) != width or not _all_numbers(fields):
            raise ScanReadError(
                f"expected {width} numbers per {what} line in {source}, got "
                f"{line.strip()[:60]!r} on line {number}"
            )
    return np.array([line.split() for line in lines], dtype=np.float64)


def _count_message(found, declared):
    return "truncated file" if found < declared else "a wrong count in the header?"


# --- helpers: PLY -------------------------------------------------------------------

_PLY_TYPES = {
    "char": "i1", "uchar": "u1", "int8": "i1", "uint8": "u1", "short": "i2", "ushort": "u2",
    "int16": "i2", "uint16": "u2", "int": "i4", "uint": "u4", "int32": "i4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_PLY_FORMATS = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}


def _read_ply(path):
    """(n, 3) vertices and the header's facts of a PLY file checked against its body.

    Every element's data is accounted for: ASCII lines one per element, binary
    sizes (list elements such as faces walked row by row) to the last byte.
    """
    source = str(path)
    data = _read_bytes(path, ScanReadError)
    if not re.match(rb"ply\r?\n", data):
        raise ScanReadError(f"expected a PLY file starting with 'ply', got {data[:16]!r}: {path}")
    mark = data.find(b"\nend_header")
    eol = data.find(b"\n", mark + 1) if mark >= 0 else -1
    if eol < 0 or data[mark + 11 : eol].strip():
        raise ScanReadError(f"expected a PLY header ending in an 'end_header' line: {path}")
    fmt, elements = _parse_ply_header(data[:mark].decode("latin-1"), source)
    position = next((i for i, e in enumerate(elements) if e["name"] == "vertex"), None)
    if position is None or elements[position]["count"] == 0:
        raise ScanReadError(f"expected a PLY file with vertices, got none declared: {path}")
    vertex = elements[position]
    names = [name for name, _, _ in vertex["props"]]
    if any(count for _, _, count in vertex["props"]) or not {"x", "y", "z"} <= set(names):
        raise ScanReadError(
            f"expected fixed-size vertex properties with x, y and z in {source}, got {names}"
        )
    n = vertex["count"]
    faces = next((e["count"] for e in elements if e["name"] == "face"), 0)
    info = {"encoding": fmt, "vertex_count": n, "faces": faces}
    declared = ", ".join(f"{e['count']} {e['name']}" for e in elements)
    if fmt == "ascii":
        first = data[: eol + 1].count(b"\n") + 1
        lines, numbers = _ascii_rows(data[eol + 1 :].decode("latin-1"), first, source)
        total = sum(e["count"] for e in elements)
        if len(lines) != total:
            raise ScanReadError(
                f"expected {total} data lines as the PLY header declares ({declared}), got "
                f"{len(lines)} ({_count_message(len(lines), total)}): {path}"
            )
        skip = sum(e["count"] for e in elements[:position])
        rows = slice(skip, skip + n)
        table = _parse_table(lines[rows], numbers[rows], len(names), source, "vertex")
        return table[:, [names.index(c) for c in "xyz"]], info
    order = _PLY_FORMATS[fmt]
    offset = start = eol + 1
    for i, element in enumerate(elements):
        if i == position:
            vertex_offset = offset
        offset += _ply_element_size(data, offset, element, order, source, n)
    expected, found = offset - start, len(data) - start
    if expected != found:
        raise ScanReadError(
            f"expected {expected} bytes of data as the PLY header declares ({declared}), got "
            f"{found} ({_count_message(found, expected)}): {path}"
        )
    dtype = np.dtype([(name, order + code) for name, code, _ in vertex["props"]])
    rows = np.frombuffer(data, dtype=dtype, count=n, offset=vertex_offset)
    return np.column_stack([rows[c] for c in "xyz"]).astype(np.float64), info


def _parse_ply_header(text, source):
    """The format and the elements (name, count, properties) of a PLY header."""
    fmt, elements = None, []
    for number, line in enumerate(text.split("\n"), start=1):
        fields = line.split()
        if number == 1 or not fields or fields[0] in ("comment", "obj_info"):
            continue
        seen = f"on PLY header line {number} of {source}, got {line.strip()[:60]!r}"
        if fields[0] == "format":
            if len(fields) != 3 or fields[1] not in _PLY_FORMATS:
                raise ScanReadError(
                    f"expected 'format ascii|binary_little_endian|binary_big_endian 1.0' {seen}"
                )
            fmt = fields[1]
        elif fields[0] == "element":
            if len(fields) != 3 or not re.fullmatch(r"[0-9]+", fields[2]):
                raise ScanReadError(f"expected 'element NAME COUNT' {seen}")
            elements.append({"name": fields[1], "count": int(fields[2]), "props": []})
        elif fields[0] == "property":
            scalar = len(fields) == 3 and fields[1] in _PLY_TYPES
            listed = (
                len(fields) == 5
                and fields[1] == "list"
                and _PLY_TYPES.get(fields[2], "f")[0] in "iu"
                and fields[3] in _PLY_TYPES
            )
            if not elements or not (scalar or listed):
                raise ScanReadError(
                    f"expected 'property TYPE NAME' or 'property list COUNT_TYPE TYPE NAME' "
                    f"after an element {seen}"
                )
            props = elements[-1]["props"]
            if fields[-1] in {name for name, _, _ in props}:
                raise ScanReadError(f"expected each property once per element {seen}")
            props.append(
                (fields[-1], _PLY_TYPES[fields[-2]], _PLY_TYPES[fields[2]] if listed else None)
            )
        else:
            raise ScanReadError(f"expected a PLY header line (format, element, property) {seen}")
    if fmt is None:
        raise ScanReadError(f"expected a 'format' line in the PLY header of {source}")
    return fmt, elements


def _ply_element_size(data, offset, element, order, source, vertices):
    """Bytes taken by a binary PLY element starting at ``offset``; more than left if cut short.

    Face vertex indices are checked too (3 or more per face, each naming one of
    the ``vertices``): a wrong vertex count can leave the faces' bytes still
    adding up, but then not as faces.
    """
    props, count = element["props"], element["count"]
    fixed = sum(np.dtype(code).itemsize for _, code, length in props if length is None)
    if not any(length for _, _, length in props) or count == 0:
        return count * fixed
    # every row carries at least its fixed part and its list lengths
    least = fixed + sum(np.dtype(length).itemsize for _, _, length in props if length)
    if offset + count * least > len(data):
        return len(data) - offset + 1
    # fast path: every row has the lists of the first row (a triangle mesh)
    row, lengths = [], []
    position = offset
    for name, code, length in props:
        if length is None:
            row.append((name, order + code))
            position += np.dtype(code).itemsize
            continue
        items = int(np.frombuffer(data, order + length, 1, position)[0])
        row += [(f"n:{name}", order + length), (name, order + code, (max(items, 0),))]
        lengths.append((name, items, code))
        position += np.dtype(length).itemsize + max(items, 0) * np.dtype(code).itemsize
    row = np.dtype(row)
    if offset + count * row.itemsize <= len(data):
        rows = np.frombuffer(data, row, count, offset)
        if all((rows[f"n:{name}"] == items).all() for name, items, _ in lengths):
            for name, items, code in lengths:
                if _is_face_index(element, name, code):
                    indices = rows[name]
                    low, high = (indices.min(), indices.max()) if items > 0 else (0, 0)
                    _check_faces(items, low, high, vertices, source)
            return count * row.itemsize
    return _ply_walk(data, offset, element, order, source, vertices)


def _ply_walk(data, offset, element, order, source, vertices):
    """Size of a binary PLY element with lists of varying length, row by row."""
    start = offset
    steps = []
    for name, code, length in element["props"]:
        size = np.dtype(code).itemsize
        if length is None:
            steps.append((size, None))
            continue
        indices = order + "{}" + _STRUCT[code] if _is_face_index(element, name, code) else None
        steps.append((np.dtype(length).itemsize, (order + _STRUCT[length], size, indices)))
    fewest, low, high = np.inf, 0, 0
    for _ in range(element["count"]):
        for size, listed in steps:
            if listed is not None:
                if offset + size > len(data):
                    return len(data) - start + 1
                (items,) = struct.unpack_from(listed[0], data, offset)
                if listed[2] is not None:
                    fewest = min(fewest, items)
                    if items > 0 and offset + size + items * listed[1] <= len(data):
                        values = struct.unpack_from(listed[2].format(items), data, offset + size)
                        low, high = min(low, *values), max(high, *values)
                offset += max(items, 0) * listed[1]
            offset += size
    if fewest < np.inf:
        _check_faces(fewest, low, high, vertices, source)
    return offset - start


def _is_face_index(element, name, code):
    """Whether a list property holds a face's vertex indices (as integers)."""
    return (
        element["name"] == "face"
        and name in ("vertex_indices", "vertex_index")
        and (code in _STRUCT)
    )


def _check_faces(fewest, low, high, vertices, source):
    if fewest < 3 or low < 0 or high >= vertices:
        raise ScanReadError(
            f"expected faces of 3 or more indices from 0 to {vertices - 1} in {source}, got "
            f"faces of {fewest} and indices from {low} to {high} (a wrong count in the header, "
            "or a damaged file?)"
        )


#: struct codes of the integer types PLY list lengths are written in.
_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I"}


# --- helpers: PCD -------------------------------------------------------------------

_PCD_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT",
             "POINTS", "DATA")  # fmt: skip
_PCD_TYPES = {
    ("F", 4): "f4", ("F", 8): "f8", ("I", 1): "i1", ("I", 2): "i2", ("I", 4): "i4",
    ("I", 8): "i8", ("U", 1): "u1", ("U", 2): "u2", ("U", 4): "u4", ("U", 8): "u8",
}  # fmt: skip
_PCD_DATA = ("ascii", "binary", "binary_compressed")


def _read_pcd(path):
    """(n, 3) points and the header's facts of a PCD file checked against its body."""
    source = str(path)
    data = _read_bytes(path, ScanReadError)
    header, start, number = {}, 0, 0
    while "DATA" not in header:
        eol = data.find(b"\n", start)
        if eol < 0:
            raise ScanReadError(
                f"expected a PCD header ending in a 'DATA {'|'.join(_PCD_DATA)}' line: {path}"
            )
        line = data[start:eol].decode("latin-1").strip()
        start, number = eol + 1, number + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        if key not in _PCD_KEYS or key in header:
            raise ScanReadError(
                f"expected PCD header lines {', '.join(_PCD_KEYS)} (each once), got "
                f"{line[:60]!r} on line {number} of {source}"
            )
        header[key] = values
    fields, dtype, n, kind = _pcd_layout(header, source)
    info = {"encoding": kind, "vertex_count": n, "width": int(header["WIDTH"][0])}
    if kind == "ascii":
        lines, numbers = _ascii_rows(data[start:].decode("latin-1"), number + 1, source)
        if len(lines) != n:
            raise ScanReadError(
                f"expected {n} data lines as the PCD header declares, got {len(lines)} "
                f"({_count_message(len(lines), n)}): {path}"
            )
        width = sum(int(c) for c in header["COUNT"])
        table = _parse_table(lines, numbers, width, source, "point")
        return table[:, [fields.index(c) for c in "xyz"]], info
    body = len(data) - start
    if kind == "binary":
        if body != n * dtype.itemsize:
            raise ScanReadError(
                f"expected {n * dtype.itemsize} bytes of data as the PCD header declares ({n} "
                f"points of {dtype.itemsize} bytes), got {body} "
                f"({_count_message(body, n * dtype.itemsize)}): {path}"
            )
        rows = np.frombuffer(data, dtype=dtype, count=n, offset=start)
        return np.column_stack([rows[c] for c in "xyz"]).astype(np.float64), info
    sizes = struct.unpack_from("<II", data, start) if body >= 8 else (body, -1)
    if body < 8 or body - 8 < sizes[0] or sizes[1] != n * dtype.itemsize:
        raise ScanReadError(
            f"expected compressed data of {n * dtype.itemsize} bytes as the PCD header declares "
            f"({n} points), got a block of {max(body - 8, 0)} bytes declaring "
            f"{sizes[0]} -> {sizes[1]} (truncated file?): {path}"
        )
    cloud = _open3d().io.read_point_cloud(
        source, format="pcd", remove_nan_points=False, remove_infinite_points=False
    )
    points = np.asarray(cloud.points, dtype=np.float64)
    if len(points) != n:
        raise ScanReadError(
            f"expected {n} points from the compressed data of {source}, got {len(points)}"
        )
    return points, info


def _pcd_layout(header, source):
    """Field names, the binary row dtype, the point count and the data kind of a PCD header."""
    absent = [key for key in ("FIELDS", "SIZE", "TYPE", "WIDTH") if key not in header]
    if absent:
        raise ScanReadError(f"expected PCD header lines {', '.join(absent)} in {source}")
    fields = header["FIELDS"]
    header.setdefault("COUNT", ["1"] * len(fields))
    header.setdefault("HEIGHT", ["1"])
    lists = [header[key] for key in ("SIZE", "TYPE", "COUNT")]
    if any(len(values) != len(fields) for values in lists):
        raise ScanReadError(
            f"expected SIZE, TYPE and COUNT for each of FIELDS {' '.join(fields)} in {source}, "
            f"got {', '.join(str(len(v)) for v in lists)} values"
        )
    numbers = {}
    for key in ("WIDTH", "HEIGHT", "POINTS"):
        values = header.get(key, [])
        if key in header and (len(values) != 1 or not re.fullmatch(r"[0-9]+", values[0])):
            raise ScanReadError(f"expected {key} as a whole number in {source}, got {values}")
        numbers[key] = int(values[0]) if values else None
    n = numbers["WIDTH"] * numbers["HEIGHT"]
    if numbers["POINTS"] is not None and numbers["POINTS"] != n:
        raise ScanReadError(
            f"expected POINTS = WIDTH x HEIGHT = {n} in {source}, got POINTS {numbers['POINTS']}"
        )
    if n == 0:
        raise ScanReadError(f"expected points in {source}, got a PCD header declaring none")
    if any(fields.count(c) != 1 for c in "xyz"):
        raise ScanReadError(
            f"expected fields x, y and z once each in {source}, got FIELDS {' '.join(fields)}"
        )
    row = []
    for i, (name, size, kind, count) in enumerate(zip(fields, *lists)):
        code = _PCD_TYPES.get((kind, int(size) if size.isdigit() else 0))
        if code is None or not count.isdigit() or int(count) < 1:
            raise ScanReadError(
                f"expected TYPE F with SIZE 4 or 8, or I/U with 1, 2, 4 or 8, and a COUNT of 1 "
                f"or more for field {name!r} of {source}, got {kind} {size} {count}"
            )
        if name in "xyz" and int(count) != 1:
            raise ScanReadError(f"expected COUNT 1 for field {name} of {source}, got {count}")
        unique = name if fields.count(name) == 1 else f"_{i}"  # PCL pads with fields "_"
        row.append((unique, "<" + code, (int(count),)) if int(count) > 1 else (unique, "<" + code))
    kind = header["DATA"]
    if len(kind) != 1 or kind[0] not in _PCD_DATA:
        raise ScanReadError(f"expected DATA {' or '.join(_PCD_DATA)} in {source}, got {kind}")
    columns = []
    for name, count in zip(fields, header["COUNT"]):
        columns += [name] * int(count)
    return columns, np.dtype(row), n, kind[0]


# --- helpers: meshes and NumPy --------------------------------------------------------


def _read_obj(path):
    """(n, 3) vertices of a Wavefront OBJ file (its ``v`` lines, with or without faces); facts."""
    source = str(path)
    text = _decode_text(_read_bytes(path, ScanReadError), source, "OBJ file", ScanReadError)
    lines = _LINE_BREAK.split(text)
    rows = [(number, line) for number, line in enumerate(lines, 1) if line.split()[:1] == ["v"]]
    if not rows:
        raise ScanReadError(f"expected 'v x y z' vertex lines in {source}, got none")
    columns = [line.split()[1:4] for _, line in rows]
    short = next((row for row, fields in zip(rows, columns) if len(fields) < 3), None)
    if short:
        raise ScanReadError(
            f"expected 'v x y z' on line {short[0]} of {source}, got {short[1].strip()[:60]!r}"
        )
    points = _text_floats(columns, rows, "'v x y z' vertex lines", source)
    last = max(number for number, line in enumerate(lines, 1) if line.strip())
    if not text.endswith(("\n", "\r")) and last == rows[-1][0]:
        _check_last_row(columns, rows[-1], source)
    faces = sum(1 for line in lines if line.split()[:1] == ["f"])
    return points, {"vertex_count": len(points), "faces": faces}


def _read_off(path):
    """(n, 3) vertices of an ASCII OFF file checked against the counts it declares; facts."""
    source = str(path)
    text = _decode_text(_read_bytes(path, ScanReadError), source, "OFF file", ScanReadError)
    lines, numbers = _ascii_rows(text, 1, source)
    content = [line.split("#")[0] for line in lines]
    keep = np.array([bool(line.strip()) for line in content], dtype=bool)
    lines, numbers = list(itertools.compress(content, keep)), numbers[keep]
    first = lines[0].split() if lines else [""]
    if not re.fullmatch(r"[A-Z]*OFF", first[0]) or "BINARY" in first:
        raise ScanReadError(f"expected an ASCII OFF file starting with 'OFF': {path}")
    start = 1 if len(first) > 1 or len(lines) < 2 else 2  # counts on the 'OFF' line or the next
    counts = first[1:] if start == 1 else lines[1].split()
    if len(counts) < 2 or not all(re.fullmatch(r"[0-9]+", c) for c in counts[:2]):
        raise ScanReadError(f"expected 'VERTICES FACES EDGES' counts in the OFF header of {path}")
    nv, nf = int(counts[0]), int(counts[1])
    found = len(lines) - start
    if nv == 0 or found != nv + nf:
        raise ScanReadError(
            f"expected {nv + nf} data lines as the OFF header declares ({nv} vertices, {nf} "
            f"faces), got {found} ({_count_message(found, nv + nf)}): {path}"
        )
    width = max(3, len(lines[start].split()))  # x y z, and colours in a COFF file
    rows = slice(start, start + nv)
    points = _parse_table(lines[rows], numbers[rows], width, source, "vertex")[:, :3]
    return points, {"vertex_count": nv, "faces": nf}


def _read_stl(path):
    """(3 × triangles, 3) corners of a binary or ASCII STL file checked whole; facts."""
    source = str(path)
    data = _read_bytes(path, ScanReadError)
    if len(data) >= 84 and len(data) == 84 + 50 * struct.unpack_from("<I", data, 80)[0]:
        row = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])
        triangles = np.frombuffer(data, row, offset=84)
        return triangles["corners"].reshape(-1, 3).astype(np.float64), {"faces": len(triangles)}
    text = data.decode("latin-1")
    words = text.split()
    if words[:1] != ["solid"] or "endsolid" not in words[-3:]:
        raise ScanReadError(
            f"expected a binary STL of 84 + 50 x (triangles it declares) bytes or an ASCII STL "
            f"from 'solid' to 'endsolid', got {len(data)} bytes that are neither (truncated "
            f"file?): {path}"
        )
    lines = _LINE_BREAK.split(text)
    rows = [(n, line) for n, line in enumerate(lines, 1) if line.split()[:1] == ["vertex"]]
    facets = sum(1 for line in lines if line.split()[:1] == ["facet"])
    columns = [line.split()[1:] for _, line in rows]
    if not rows or len(rows) != 3 * facets or any(len(c) != 3 for c in columns):
        raise ScanReadError(
            f"expected 3 'vertex x y z' lines for each of the {facets} facets of {source}, got "
            f"{len(rows)} vertex lines"
        )
    return _text_floats(columns, rows, "'vertex x y z'", source), {"faces": facets}


def _sample_mesh(path, sample_surface, rng):
    """``sample_surface`` points on the faces of a mesh, read by trimesh."""
    import trimesh

    if not isinstance(sample_surface, (int, np.integer)) or sample_surface < 1:
        raise InputError(f"expected sample_surface as a positive int, got {sample_surface!r}")
    logger = logging.getLogger("trimesh")
    level = logger.level
    logger.setLevel(logging.CRITICAL)  # trimesh logs tracebacks; geomark reports errors itself
    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for bad files
        raise ScanReadError(f"expected a readable mesh, got {type(exc).__name__}: {path}") from None
    finally:
        logger.setLevel(level)
    if len(mesh.faces) == 0:
        raise ScanReadError(f"expected a mesh with faces to sample, got none: {path}")
    seed = int(check_rng(rng).integers(2**31))
    points, _ = trimesh.sample.sample_surface(mesh, int(sample_surface), seed=seed)
    return np.asarray(points, dtype=np.float64)


_NPY_HEADERS = {
    (1, 0): np.lib.format.read_array_header_1_0,
    (2, 0): np.lib.format.read_array_header_2_0,
}


def _read_numpy(path):
    """(n, 3) float of an .npy file, or of the ``points`` (or only) array of an .npz."""
    source = str(path)
    if path.suffix.lower() == ".npy":
        with open(path, "rb") as f:
            array = _read_npy(f, path.stat().st_size, source)
        return array[:, :3].astype(np.float64)
    try:
        with zipfile.ZipFile(path) as archive:
            names = [name for name in archive.namelist() if name.endswith(".npy")]
            if not names:
                raise ScanReadError(f"expected an array in {path}, got an archive without any")
            if "points.npy" not in names and len(names) > 1:
                raise ScanReadError(
                    f"expected an array named 'points' (or a single array) in {path}, got "
                    f"arrays {', '.join(name[:-4] for name in names)}"
                )
            name = "points.npy" if "points.npy" in names else names[0]
            with archive.open(name) as f:
                array = _read_npy(f, archive.getinfo(name).file_size, f"{source}:{name[:-4]}")
    except GeomarkError:
        raise
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, NotImplementedError) as exc:
        raise ScanReadError(
            f"expected a NumPy .npz (zip) archive, got {type(exc).__name__}: {exc}: {path}"
        ) from None
    return array[:, :3].astype(np.float64)


def _read_npy(f, size, source):
    """The array of an .npy stream of ``size`` bytes, its header checked before any allocation.

    Object arrays are refused outright: geomark never unpickles (numpy's own
    advice on pickles does not apply and is not passed on).
    """
    try:
        read_header = _NPY_HEADERS.get(np.lib.format.read_magic(f))
        shape, fortran, dtype = read_header(f) if read_header else (None, None, None)
    except Exception:  # numpy parses the header as Python literals: many errors can come
        raise ScanReadError(
            f"expected a NumPy .npy header, got an unreadable one (not .npy, or damaged): {source}"
        ) from None
    if read_header is None:
        raise ScanReadError(f"expected a .npy file of format 1.0 or 2.0: {source}")
    if dtype.hasobject:
        raise ScanReadError(
            f"expected a numeric array in {source}, got an array of Python objects, "
            "which geomark does not load"
        )
    if dtype.names or dtype.kind not in "iuf":
        raise ScanReadError(f"expected a numeric array in {source}, got dtype {dtype}")
    if len(shape) != 2 or shape[1] < 3:
        raise ScanReadError(f"expected an (n, 3) array in {source}, got shape {shape}")
    expected, found = shape[0] * shape[1] * dtype.itemsize, size - f.tell()
    if found != expected:
        raise ScanReadError(
            f"expected {expected} bytes of data for a {shape} {dtype} array as the .npy header "
            f"declares, got {found} ({_count_message(found, expected)}): {source}"
        )
    array = np.frombuffer(f.read(expected), dtype=dtype)
    return array.reshape(shape, order="F" if fortran else "C")


def _open3d():
    import open3d as o3d

    # Open3D prints its own warnings to the console; geomark reports errors itself.
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d
