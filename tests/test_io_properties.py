"""Property tests: a damaged scan file gives a clean GeomarkError or exactly its points.

Each file is written here, independently of geomark's writers, from a small
cloud of millimetre coordinates with three decimals (exact in text, and
compared with their float32 values for binary formats). Damage is a cut at
any byte, or one edit of the header: a line deleted, a line repeated, or one
of its whole numbers replaced. A plain XYZ file has no count to check a cut
against: cut at a line break it holds fewer rows, so there the points read
must be the first rows of the cloud, each exactly.
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from geomark import GeomarkError, read_scan

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True)

clouds = (
    st.integers(1, 12)
    .flatmap(lambda n: arrays(np.int64, (n, 3), elements=st.integers(-2_000_000, 2_000_000)))
    .map(lambda ints: ints / 1000.0)
)

edits = st.tuples(
    st.sampled_from(["delete", "repeat", "number"]),
    st.integers(0, 1000),  # which header line (modulo their number)
    st.integers(0, 1000),  # which whole number on it (modulo their number)
    st.integers(0, 30),  # the number written instead
)


def _rows(points):
    return "".join(f"{x:.3f} {y:.3f} {z:.3f}\n" for x, y, z in points).encode()


def _ply(points, binary):
    fmt = "binary_little_endian" if binary else "ascii"
    header = [
        "ply",
        f"format {fmt} 1.0",
        "comment 3 scanners, 2 heads",
        f"element vertex {len(points)}",
        "property float x",
        "property float y",
        "property float z",
        "end_header",
    ]
    body = points.astype("<f4").tobytes() if binary else _rows(points)
    return header, body


def _ply_mesh(points):
    header, body = _ply(points, binary=True)
    n = len(points)
    faces = [(i % n, (i + 1) % n, (i + 2) % n) for i in range(n)]
    header[-1:] = [f"element face {n}", "property list uchar int vertex_indices", "end_header"]
    face_rows = np.zeros(n, dtype=[("n", "u1"), ("v", "<i4", (3,))])
    face_rows["n"], face_rows["v"] = 3, faces
    return header, body + face_rows.tobytes()


def _pcd(points, binary):
    n = len(points)
    header = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        "FIELDS x y z",
        "SIZE 4 4 4",
        "TYPE F F F",
        "COUNT 1 1 1",
        f"WIDTH {n}",
        "HEIGHT 1",
        "VIEWPOINT 0 0 0 1 0 0 0",
        f"POINTS {n}",
        f"DATA {'binary' if binary else 'ascii'}",
    ]
    body = points.astype("<f4").tobytes() if binary else _rows(points)
    return header, body


def _npy(points):
    import io

    stream = io.BytesIO()
    np.save(stream, points)
    return stream.getvalue()


FORMATS = {
    # name: (suffix, (header lines, body) or whole bytes, expected points)
    "ply_ascii": (".ply", lambda p: _ply(p, False), lambda p: p),
    "ply_binary": (".ply", lambda p: _ply(p, True), lambda p: p.astype("<f4")),
    "ply_mesh": (".ply", _ply_mesh, lambda p: p.astype("<f4")),
    "pcd_ascii": (".pcd", lambda p: _pcd(p, False), lambda p: p),
    "pcd_binary": (".pcd", lambda p: _pcd(p, True), lambda p: p.astype("<f4")),
    "pts": (".pts", lambda p: ([str(len(p))], _rows(p)), lambda p: p),
    "npy": (".npy", _npy, lambda p: p),
}


def _bytes(made):
    if isinstance(made, bytes):
        return made
    header, body = made
    return ("\n".join(header) + "\n").encode() + body


def _read(data, suffix):
    """Points read from ``data``, or None when geomark refused the file cleanly."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"scan{suffix}"
        path.write_bytes(data)
        try:
            return read_scan(path).points
        except GeomarkError as exc:
            assert "\n" not in str(exc)
            return None


@pytest.mark.parametrize("kind", FORMATS)
@SETTINGS
@given(points=clouds, cut=st.floats(0.0, 1.0, exclude_max=True))
def test_a_cut_file_is_refused_or_whole(kind, points, cut):
    suffix, make, expected = FORMATS[kind]
    data = _bytes(make(points))
    assert np.array_equal(_read(data, suffix), expected(points))
    read = _read(data[: int(cut * len(data))], suffix)
    assert read is None or np.array_equal(read, expected(points))


@SETTINGS
@given(points=clouds, cut=st.floats(0.0, 1.0, exclude_max=True))
def test_a_cut_xyz_file_gives_whole_first_rows_only(points, cut):
    data = b"# x y z in mm\n" + _rows(points)
    assert np.array_equal(_read(data, ".xyz"), points)
    kept = data[: int(cut * len(data))]
    read = _read(kept, ".xyz")
    if read is not None:
        whole_rows = kept.count(b"\n") - 1 + (0 if kept.endswith(b"\n") else 1)
        assert len(read) == whole_rows and np.array_equal(read, points[: len(read)])


@pytest.mark.parametrize("kind", ["ply_ascii", "ply_binary", "pcd_ascii", "pcd_binary", "pts"])
@SETTINGS
@given(points=clouds, edit=edits)
def test_an_edited_header_is_refused_or_harmless(kind, points, edit):
    suffix, make, expected = FORMATS[kind]
    header, body = make(points)
    result = _read(_bytes((_edit(header, edit), body)), suffix)
    assert result is None or np.array_equal(result, expected(points))


@SETTINGS
@given(points=clouds, dim=st.integers(0, 1), value=st.integers(0, 40))
def test_an_npy_shape_edit_is_refused_or_harmless(points, dim, value):
    import io

    shape = list(points.shape)
    shape[dim] = value
    stream = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": tuple(shape)}
    np.lib.format.write_array_header_1_0(stream, header)
    result = _read(stream.getvalue() + points.astype("<f8").tobytes(), ".npy")
    assert result is None or np.array_equal(result, points)


def _edit(header, edit):
    """The header lines with one line deleted or repeated, or one whole number replaced."""
    op, line, token, value = edit
    lines = list(header)
    i = line % len(lines)
    if op == "delete":
        del lines[i]
    elif op == "repeat":
        lines.insert(i, lines[i])
    else:
        numbers = list(re.finditer(r"\d+", lines[i]))
        if numbers:
            match = numbers[token % len(numbers)]
            lines[i] = lines[i][: match.start()] + str(value) + lines[i][match.end() :]
    return lines
