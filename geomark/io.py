"""Reading and writing scans, CAESAR landmark files and marker sets.

Point clouds come in as plain ``(n, 3)`` float64 arrays wrapped in a
:class:`Scan`; Open3D and trimesh do the parsing of the binary formats and stay
behind this module (and :mod:`geomark.preprocess`).
"""

from __future__ import annotations

import csv
import dataclasses
import io as _io
import json
import os
import re
from pathlib import Path

import numpy as np

from ._validation import check_points, check_rng
from .errors import InputError, LandmarkError, ScanReadError
from .markers import MARKER_NAMES, MarkerSet

#: Suffixes read as point clouds by Open3D.
CLOUD_SUFFIXES = (".ply", ".pcd")
#: Suffixes read as text columns by :func:`read_xyz`.
TEXT_SUFFIXES = (".xyz", ".pts", ".txt", ".csv", ".asc")
#: Suffixes read as meshes by trimesh (PLY meshes are read by Open3D's cloud reader
#: unless a surface sample is asked for).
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
        What the reader learnt on the way (format, path, declared counts...).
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
        PLY (ascii or binary), PCD, XYZ/PTS/TXT/CSV/ASC, NPY/NPZ, OBJ/OFF/STL.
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

    Raises
    ------
    ScanReadError
        Missing file, a directory, empty, truncated or unparsable content.
    """
    path = Path(path)
    if units not in (None, "mm", "m", "cm"):
        raise InputError(f"expected units 'mm', 'm' or 'cm', got {units!r}")
    if not path.exists():
        raise ScanReadError(f"expected a scan file, got no such file: {path}")
    if path.is_dir():
        raise ScanReadError(f"expected a scan file, got a directory: {path}")
    if path.stat().st_size == 0:
        raise ScanReadError(f"expected a scan file with points, got an empty file: {path}")
    suffix = path.suffix.lower()
    metadata = {"path": str(path), "format": suffix.lstrip(".")}
    if suffix in NUMPY_SUFFIXES:
        points = _read_numpy(path)
    elif suffix in TEXT_SUFFIXES:
        points = read_xyz(path)
    elif suffix == ".ply" and sample_surface is None:
        metadata.update(_check_ply(path))
        points = _read_open3d_cloud(path)
    elif suffix == ".pcd":
        points = _read_open3d_cloud(path)
    elif suffix in MESH_SUFFIXES or suffix == ".ply":
        points = _read_mesh(path, sample_surface=sample_surface, rng=rng)
        metadata["sampled"] = sample_surface
    else:
        raise ScanReadError(
            f"expected a scan with suffix {', '.join(SCAN_SUFFIXES)}, got {suffix or 'none'!r}: "
            f"{path}"
        )
    if len(points) == 0:
        raise ScanReadError(f"expected points, got none in {path}")
    points = check_points(points, name=f"points in {path.name}", error=ScanReadError)
    return Scan(points, name=path.name, units=units, metadata=metadata)


def read_xyz(path):
    """(n, 3) float : the first three columns of a whitespace/comma text file.

    A header line (any line whose first field is not a number) is skipped, and
    so is the point count line of a PTS file.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ScanReadError(f"expected a text point file, got binary data: {path}") from None
    lines = [line for line in text.splitlines() if line.strip()]
    if lines and not _is_number_row(lines[0]):
        lines = lines[1:]
    if lines and len(_fields(lines[0])) == 1:
        lines = lines[1:]  # the point count of a PTS file
    if not lines:
        raise ScanReadError(f"expected rows of x y z, got no numeric rows: {path}")
    try:
        rows = [_fields(line)[:3] for line in lines]
        points = np.array(rows, dtype=np.float64)
    except ValueError:
        raise ScanReadError(
            f"expected rows of at least 3 numbers, got {lines[0][:60]!r}... in {path}"
        ) from None
    if points.ndim != 2 or points.shape[1] != 3:
        raise ScanReadError(f"expected rows of at least 3 numbers in {path}")
    return points


def write_ply(path, points, *, binary=True, dtype=np.float32):
    """Write ``points`` (n, 3) as a PLY point cloud (binary little-endian by default).

    ``float32`` keeps a 2 m scan to 0.1 µm, at half the size of float64.
    """
    points = check_points(points)
    dtype = np.dtype(dtype)
    kind = {np.dtype(np.float32): "float", np.dtype(np.float64): "double"}[dtype]
    fmt = "binary_little_endian" if binary else "ascii"
    header = (
        f"ply\nformat {fmt} 1.0\ncomment written by geomark\n"
        f"element vertex {len(points)}\n"
        f"property {kind} x\nproperty {kind} y\nproperty {kind} z\nend_header\n"
    )
    path = Path(path)
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        if binary:
            f.write(points.astype(dtype.newbyteorder("<")).tobytes())
        else:
            np.savetxt(f, points, fmt="%.9g")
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


@dataclasses.dataclass
class Landmarks:
    """Landmarks of one subject.

    Attributes
    ----------
    points : dict of str to (3,) float
        Landmark positions in mm, keyed by canonical CAESAR name
        (:data:`CAESAR_LANDMARKS`; unknown names are kept as written, trimmed).
    subject_id : str
    missing : list of str
        Landmarks the file lists as not found (id or coordinate −999).
    """

    points: dict
    subject_id: str = ""
    missing: list = dataclasses.field(default_factory=list)

    def __post_init__(self):
        points = {}
        for name, value in self.points.items():
            value = np.asarray(value, dtype=np.float64)
            if value.shape != (3,):
                raise LandmarkError(
                    f"expected landmark {name!r} as 3 coordinates, got shape {value.shape}"
                )
            points[canonical_landmark_name(name)] = value
        self.points = points
        self.missing = [canonical_landmark_name(name) for name in self.missing]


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
        When the file is missing, has no ``AUX =`` ... ``END =`` block, or a
        landmark line cannot be parsed.
    """
    path = Path(path)
    if not path.is_file():
        kind = "a directory" if path.is_dir() else "no such file"
        raise LandmarkError(f"expected a landmark file, got {kind}: {path}")
    try:
        text = path.read_text(encoding="latin-1")
    except OSError as exc:
        raise LandmarkError(f"expected a readable landmark file, got {exc}") from None
    return parse_landmarks(text, source=str(path))


def parse_landmarks(text, *, source="<text>"):
    """Parse the text of a CAESAR ``.lnd`` file (see :func:`read_landmarks`)."""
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
    points, missing = {}, []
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
        if MISSING_VALUE in (ident, x, y, z):
            missing.append(name)
        else:
            points[name] = np.array([x, y, z])
    return Landmarks(points, subject_id=subject_id, missing=missing)


def write_landmarks(path, landmarks, *, subject_id=""):
    """Write landmarks (a :class:`Landmarks` or a name → (3,) dict) as a CAESAR .lnd file.

    Landmarks listed as missing are written with id and coordinates −999, as
    CAESAR does.
    """
    if not isinstance(landmarks, Landmarks):
        landmarks = Landmarks(dict(landmarks), subject_id=subject_id)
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
    Path(path).write_text(out.getvalue(), encoding="latin-1")
    return Path(path)


# --- marker sets -------------------------------------------------------------


def read_markers(path):
    """Read a :class:`MarkerSet` from marker JSON or CSV (by suffix)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"expected a marker file, got no such file: {path}")
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() == ".csv":
        return _markers_from_csv(text, source=str(path))
    return MarkerSet.from_json(text)


def write_markers(path, markers):
    """Write a :class:`MarkerSet` as marker JSON, or CSV when ``path`` ends in .csv.

    The file is written whole to a temporary name, then renamed, so an
    interrupted run never leaves half a result behind.
    """
    path = Path(path)
    if path.suffix.lower() == ".csv":
        out = _io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["marker", "x", "y", "z", "flags"])
        for name, xyz in zip(MARKER_NAMES, markers.to_array()):
            writer.writerow([name, *(f"{v:.3f}" for v in xyz), ";".join(markers.flags[name])])
        text = out.getvalue()
    else:
        text = markers.to_json(indent=2) + "\n"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path


# --- helpers -----------------------------------------------------------------


def _markers_from_csv(text, *, source):
    rows = list(csv.DictReader(_io.StringIO(text)))
    if not rows or not {"marker", "x", "y", "z"} <= set(rows[0]):
        raise InputError(f"expected CSV columns marker,x,y,z[,flags] in {source}")
    markers, flags = {}, {}
    for row in rows:
        try:
            markers[row["marker"]] = [float(row[c]) for c in "xyz"]
        except ValueError:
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


def _fields(line):
    return line.replace(",", " ").replace(";", " ").split()


def _is_number_row(line):
    try:
        float(_fields(line)[0])
    except (ValueError, IndexError):
        return False
    return True


_PLY_SIZES = {
    "char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
    "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
    "double": 8, "float64": 8,
}  # fmt: skip


def _check_ply(path):
    """Check a PLY file's header against its body; return what the header says.

    Open3D fills a truncated PLY's missing vertices with garbage and only prints
    a warning, so the vertex data the header declares is checked here first.
    """
    with open(path, "rb") as f:
        head = f.read(65536)
    if not head.startswith(b"ply"):
        raise ScanReadError(f"expected a PLY file starting with 'ply', got {head[:16]!r}: {path}")
    end = head.find(b"end_header")
    if end < 0:
        raise ScanReadError(f"expected a PLY header ending in 'end_header': {path}")
    body_start = head.index(b"\n", end) + 1
    lines = head[:end].decode("ascii", errors="replace").splitlines()
    info = {"encoding": None, "vertex_count": None, "faces": 0}
    vertex_bytes, element = 0, None
    for line in lines:
        fields = line.split()
        if fields[:1] == ["format"] and len(fields) >= 2:
            info["encoding"] = fields[1]
        elif fields[:1] == ["element"] and len(fields) == 3:
            element = fields[1]
            if element == "vertex":
                info["vertex_count"] = int(fields[2])
            elif element == "face":
                info["faces"] = int(fields[2])
        elif fields[:1] == ["property"] and element == "vertex":
            vertex_bytes += _PLY_SIZES.get(fields[1], 0) if fields[1] != "list" else 0
    count = info["vertex_count"]
    if not count:
        raise ScanReadError(f"expected a PLY file with vertices, got none declared: {path}")
    body = Path(path).stat().st_size - body_start
    if info["encoding"] == "ascii":
        with open(path, "rb") as f:
            f.seek(body_start)
            found = sum(1 for line in f if line.strip())
        short = found < count
        found_text = f"{found} data lines"
    else:
        short = body < count * vertex_bytes
        found_text = f"{body} bytes of data for {count * vertex_bytes}"
    if short:
        raise ScanReadError(
            f"expected {count} vertices as the PLY header declares, got {found_text} "
            f"(truncated file): {path}"
        )
    return info


def _read_open3d_cloud(path):
    o3d = _open3d()
    cloud = o3d.io.read_point_cloud(str(path))
    return np.asarray(cloud.points, dtype=np.float64)


def _read_mesh(path, *, sample_surface, rng):
    import trimesh

    try:
        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for bad files
        raise ScanReadError(f"expected a readable mesh, got {type(exc).__name__}: {path}") from None
    if sample_surface is None:
        return np.asarray(mesh.vertices, dtype=np.float64)
    if len(mesh.faces) == 0:
        raise ScanReadError(f"expected a mesh with faces to sample, got none: {path}")
    seed = int(check_rng(rng).integers(2**31))
    points, _ = trimesh.sample.sample_surface(mesh, int(sample_surface), seed=seed)
    return np.asarray(points, dtype=np.float64)


def _read_numpy(path):
    try:
        data = np.load(path, allow_pickle=False)
    except (ValueError, OSError) as exc:
        raise ScanReadError(f"expected a NumPy .npy/.npz file, got {exc}: {path}") from None
    if isinstance(data, np.lib.npyio.NpzFile):
        with data:
            keys = list(data.keys())
            key = "points" if "points" in keys else (keys[0] if keys else None)
            if key is None:
                raise ScanReadError(f"expected an array in {path}, got an empty archive")
            data = data[key]
    if data.ndim != 2 or data.shape[1] < 3:
        raise ScanReadError(f"expected an (n, 3) array in {path}, got shape {data.shape}")
    return data[:, :3]


def _open3d():
    import open3d as o3d

    # Open3D prints its own warnings to the console; geomark reports errors itself.
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def read_json(path):
    """Parse a JSON file, with a one-line error when it is not JSON."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"expected a JSON file, got {exc}: {path}") from None
