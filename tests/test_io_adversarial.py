"""Readers and writers on bad and on unusual-but-valid files.

Every bad input must raise a GeomarkError subclass with one line naming what
was expected and what was found (never numpy's or Open3D's own advice), and
nothing may be written where a write was refused. Every valid file must give
exactly the points written into it.
"""

from __future__ import annotations

import io
import os
import socket
import struct

import numpy as np
import open3d as o3d
import pytest
from generic import constructed_landmarks

import geomark.io as gio
from geomark import (
    GeomarkError,
    InputError,
    LandmarkError,
    MarkerSet,
    ScanReadError,
    read_landmarks,
    read_markers,
    read_scan,
    truth_markers,
    write_markers,
)
from geomark.io import (
    Landmarks,
    Scan,
    check_output_path,
    parse_landmarks,
    read_json,
    write_landmarks,
    write_ply,
)

#: 40 points with three decimals (exact in text; float32 differs), mm.
POINTS = np.round(np.random.default_rng(7).normal(scale=[200, 100, 500], size=(40, 3)), 3)
XYZ_HEADER = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"


def _raises(error, call, *needles):
    """Call, expect ``error`` with a one-line message holding every needle; return it."""
    with pytest.raises(error) as info:
        call()
    message = str(info.value)
    assert isinstance(info.value, GeomarkError)
    assert "\n" not in message
    for needle in needles:
        assert needle in message, (needle, message)
    for advice in ("allow_pickle", "unsafe", "Traceback"):
        assert advice not in message
    return message


def _rows(points, fmt="{:.3f}", sep=" "):
    return "".join(sep.join(fmt.format(v) for v in p) + "\n" for p in points)


def _pcd_header(n, data, *, width=None, height=1, fields=XYZ_HEADER):
    width = n if width is None else width
    view = "VIEWPOINT 0 0 0 1 0 0 0"
    return f"{fields}WIDTH {width}\nHEIGHT {height}\n{view}\nPOINTS {n}\nDATA {data}\n"


def _ply_header(n, fmt, *, faces=None, comments=()):
    lines = ["ply", f"format {fmt} 1.0", *(f"comment {c}" for c in comments)]
    lines += [f"element vertex {n}", "property float x", "property float y", "property float z"]
    if faces is not None:
        lines += [f"element face {faces}", "property list uchar int vertex_indices"]
    return "\n".join([*lines, "end_header"]) + "\n"


def _tetrahedron_faces():
    return np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])


# --- bad scans ---------------------------------------------------------------------------


def test_truncated_ascii_pcd_is_refused_not_zero_filled(tmp_path):
    path = tmp_path / "cut.pcd"
    text = _pcd_header(40, "ascii") + _rows(POINTS)
    path.write_text(text[: len(text) * 2 // 3])
    _raises(ScanReadError, lambda: read_scan(path), "cut.pcd", "line break", "truncated")
    # cut at a line break: complete lines, but fewer than POINTS declares
    path.write_text(_pcd_header(40, "ascii") + _rows(POINTS[:25]))
    _raises(ScanReadError, lambda: read_scan(path), "expected 40 data lines", "got 25")


def test_binary_pcd_of_the_wrong_length_is_refused(tmp_path):
    path = tmp_path / "cut.pcd"
    body = POINTS.astype("<f4").tobytes()
    path.write_bytes(_pcd_header(40, "binary").encode() + body[:-5])
    _raises(ScanReadError, lambda: read_scan(path), "expected 480 bytes", "got 475", "truncated")
    path.write_bytes(_pcd_header(40, "binary").encode() + body + body[:12])
    _raises(ScanReadError, lambda: read_scan(path), "got 492", "wrong count")


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (("WIDTH 40", "WIDTH 41"), "POINTS = WIDTH x HEIGHT = 41"),
        (("FIELDS x y z", "FIELDS x y q"), "fields x, y and z"),
        (("SIZE 4 4 4", "SIZE 4 4"), "SIZE, TYPE and COUNT for each of FIELDS"),
        (("TYPE F F F", "TYPE F F S"), "TYPE F with SIZE 4 or 8"),
        (("COUNT 1 1 1", "COUNT 1 1 2"), "COUNT 1 for field z"),
        (("DATA ascii", "DATA zipped"), "DATA ascii or binary or binary_compressed"),
        (("POINTS 40", "POINTS lots"), "POINTS as a whole number"),
    ],
)
def test_pcd_headers_that_contradict_themselves(tmp_path, edit, needle):
    path = tmp_path / "bad.pcd"
    path.write_text((_pcd_header(40, "ascii") + _rows(POINTS)).replace(*edit))
    _raises(ScanReadError, lambda: read_scan(path), needle, "bad.pcd")


def test_truncated_compressed_pcd_is_refused(tmp_path):
    path = tmp_path / "c.pcd"
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(POINTS))
    o3d.io.write_point_cloud(str(path), cloud, compressed=True)
    data = path.read_bytes()
    path.write_bytes(data[:-50])
    _raises(ScanReadError, lambda: read_scan(path), "compressed data of 480 bytes", "truncated")


def test_ascii_ply_with_faces_missing_vertex_lines(tmp_path):
    # 4 vertices declared, 3 present: the first face line must not become a vertex
    path = tmp_path / "mesh.ply"
    faces = "".join("3 " + " ".join(map(str, f)) + "\n" for f in _tetrahedron_faces())
    path.write_text(_ply_header(4, "ascii", faces=4) + _rows(POINTS[:3]) + faces)
    _raises(ScanReadError, lambda: read_scan(path), "expected 8 data lines", "4 vertex, 4 face")
    # right number of lines, but a face line where a vertex line is expected
    path.write_text(_ply_header(4, "ascii", faces=3) + _rows(POINTS[:3]) + faces)
    _raises(ScanReadError, lambda: read_scan(path), "3 numbers per vertex line", "line 13")


def test_binary_ply_with_faces_and_a_short_vertex_block(tmp_path):
    path = tmp_path / "mesh.ply"
    faces = b"".join(struct.pack("<B3i", 3, *f) for f in _tetrahedron_faces())
    vertices = POINTS[:4].astype("<f4").tobytes()
    path.write_bytes(_ply_header(4, "binary_little_endian", faces=4).encode() + vertices + faces)
    np.testing.assert_array_equal(read_scan(path).points, POINTS[:4].astype("<f4"))
    for wrong in (3, 5, 7):  # 5 and 7 still add up to the bytes present, with empty faces
        header = _ply_header(wrong, "binary_little_endian", faces=4).encode()
        path.write_bytes(header + vertices + faces)
        _raises(ScanReadError, lambda: read_scan(path), "PLY header" if wrong == 3 else "faces of")
    path.write_bytes(
        _ply_header(4, "binary_little_endian", faces=4).encode() + vertices[:-12] + faces
    )
    _raises(ScanReadError, lambda: read_scan(path), "faces of 3 or more", "mesh.ply")


def test_ply_vertex_count_that_is_not_a_number(tmp_path):
    path = tmp_path / "lots.ply"
    path.write_text(_ply_header(4, "ascii").replace("vertex 4", "vertex lots") + _rows(POINTS[:4]))
    _raises(ScanReadError, lambda: read_scan(path), "'element NAME COUNT'", "line 3", "lots")


def test_ascii_ply_with_a_vertex_line_too_short(tmp_path):
    path = tmp_path / "short.ply"
    rows = _rows(POINTS[:4]).split("\n")
    rows[2] = rows[2].rsplit(" ", 1)[0]
    path.write_text(_ply_header(4, "ascii") + "\n".join(rows))
    _raises(ScanReadError, lambda: read_scan(path), "3 numbers per vertex line", "line 10")


@pytest.mark.parametrize("suffix", [".npy", ".npz"])
def test_object_arrays_are_refused_without_pickle_advice(tmp_path, suffix):
    path = tmp_path / f"objects{suffix}"
    array = np.array([[1.0, "a", None]] * 3, dtype=object)
    if suffix == ".npy":
        np.save(path, array, allow_pickle=True)
    else:
        np.savez(path, points=array)
    _raises(ScanReadError, lambda: read_scan(path), "Python objects", "objects")


def test_npy_header_claiming_a_trillion_rows_is_not_allocated(tmp_path):
    path = tmp_path / "huge.npy"
    header = {"descr": "<f8", "fortran_order": False, "shape": (10**12, 3)}
    stream = io.BytesIO()
    np.lib.format.write_array_header_1_0(stream, header)
    path.write_bytes(stream.getvalue() + POINTS.tobytes())
    _raises(ScanReadError, lambda: read_scan(path), "(1000000000000, 3)", "got 960")


def test_npy_with_a_header_numpy_calls_unsafe(tmp_path):
    # numpy refuses headers over 10 kB with advice to pass allow_pickle=True
    path = tmp_path / "long.npy"
    header = b"{'descr': '<f8', 'fortran_order': False, 'shape': (40, 3), }" + b" " * 20000
    path.write_bytes(b"\x93NUMPY\x02\x00" + struct.pack("<I", len(header) + 1) + header + b"\n")
    _raises(ScanReadError, lambda: read_scan(path), "NumPy .npy header", "long.npy")


def test_npz_that_is_not_a_zip(tmp_path):
    path = tmp_path / "bad.npz"
    path.write_bytes(b"PK\x03\x04 not really a zip archive" * 10)
    _raises(ScanReadError, lambda: read_scan(path), ".npz (zip) archive", "bad.npz")


def test_npz_of_several_arrays_none_named_points(tmp_path):
    np.savez(tmp_path / "two.npz", first=POINTS, second=POINTS[::-1])
    _raises(ScanReadError, lambda: read_scan(tmp_path / "two.npz"), "named 'points'", "first")
    np.savez(tmp_path / "one.npz", cloud=POINTS)
    np.testing.assert_array_equal(read_scan(tmp_path / "one.npz").points, POINTS)


def test_read_scan_of_none():
    _raises(ScanReadError, lambda: read_scan(None), "expected a scan file path", "NoneType")
    _raises(ScanReadError, lambda: read_scan(""), "an empty path")


def test_read_scan_of_a_fifo(tmp_path):
    os.mkfifo(tmp_path / "pipe.ply")
    _raises(ScanReadError, lambda: read_scan(tmp_path / "pipe.ply"), "a FIFO")


def test_text_with_decimal_commas_between_spaces_is_named(tmp_path):
    path = tmp_path / "comma.xyz"
    path.write_text(_rows(POINTS).replace(".", ","))
    _raises(ScanReadError, lambda: read_scan(path), "decimal commas?", "line 1")


def test_text_rows_of_different_lengths(tmp_path):
    path = tmp_path / "ragged.xyz"
    path.write_text(_rows(POINTS[:5]) + "1.0 2.0\n" + _rows(POINTS[5:10]))
    _raises(ScanReadError, lambda: read_scan(path), "rows of 3 fields", "got 2 on line 6")


def test_pts_count_must_match_the_rows(tmp_path):
    path = tmp_path / "scan.pts"
    path.write_text("41\n" + _rows(POINTS))
    _raises(ScanReadError, lambda: read_scan(path), "expected 41 rows", "got 40")


def test_text_cut_in_its_last_number(tmp_path):
    path = tmp_path / "cut.xyz"
    text = _rows(POINTS)
    path.write_text(text[:-3])  # "...123\n" -> "...1": the last z loses two digits
    _raises(ScanReadError, lambda: read_scan(path), "complete last line", "line 40")


def test_inf_coordinates_are_refused(tmp_path):
    path = tmp_path / "inf.npy"
    points = POINTS.copy()
    points[3, 1] = np.inf
    points[5] = np.nan
    np.save(path, points)
    _raises(ScanReadError, lambda: read_scan(path), "2 of 40 rows with NaN or inf", "1 of them")


def test_a_file_of_nan_rows_only(tmp_path):
    path = tmp_path / "nan.npy"
    np.save(path, np.full((6, 3), np.nan))
    _raises(ScanReadError, lambda: read_scan(path), "NaN in all 6")


def test_scan_from_an_array_stays_strict():
    points = POINTS.copy()
    points[0, 0] = np.nan
    _raises(InputError, lambda: Scan(points), "1 of 40 rows with NaN")


# --- bad truth -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("reader", "error"),
    [(read_landmarks, LandmarkError), (read_json, InputError), (read_markers, InputError)],
)
def test_binary_files_given_as_truth(tmp_path, reader, error):
    path = tmp_path / "truth.json"
    path.write_bytes(np.random.default_rng(0).bytes(3000))
    _raises(error, lambda: reader(path), "binary data", "truth.json")


def test_truth_markers_of_a_list():
    _raises(LandmarkError, lambda: truth_markers([1, 2, 3]), "dict of name", "got list")


def test_truth_markers_of_non_finite_landmarks():
    landmarks, _ = constructed_landmarks()
    landmarks["Lt. ASIS"] = [np.nan, 0.0, 1000.0]
    _raises(LandmarkError, lambda: truth_markers(landmarks), "finite", "Lt. ASIS")
    built = Landmarks(constructed_landmarks()[0])
    built.points["Rt. Tragion"] = np.array([np.inf, 0.0, 0.0])  # changed after it was checked
    _raises(LandmarkError, lambda: truth_markers(built), "not finite", "Rt. Tragion (for head)")


def _lnd(rows):
    body = "".join(
        f"{i:3d} 0 1 0.0 {x:10.3f} {y:10.3f} {z:10.3f} {name}\n"
        for i, (name, (x, y, z)) in enumerate(rows, start=1)
    )
    return f"SUBJECT_ID = 9\nAUX =\n{body}END =\n"


def test_duplicated_landmark_names_both_lines(tmp_path):
    rows = list(constructed_landmarks()[0].items())
    rows.append(("Lt. ASIS", (0.0, 250.0, 1000.0)))
    path = tmp_path / "dup.lnd"
    path.write_text(_lnd(rows))
    first = 3 + [name for name, _ in rows].index("Lt. ASIS")
    _raises(
        LandmarkError,
        lambda: read_landmarks(path),
        "'Lt. ASIS'",
        f"lines {first} and {len(rows) + 2}",
    )


def test_non_finite_or_absurd_landmark_names_its_line():
    text = _lnd([("Rt. ASIS", (1.0, 2.0, 3.0))]).replace("     3.000 Rt", "       nan Rt")
    _raises(LandmarkError, lambda: parse_landmarks(text, source="s.lnd"), "line 3 of s.lnd", "nan")
    text = _lnd([("Rt. ASIS", (1.0, 2.0, 3.0))]).replace("     2.000", "      -inf")
    _raises(LandmarkError, lambda: parse_landmarks(text), "finite coordinates", "on line 3")
    text = _lnd([("Rt. ASIS", (1.0, 2.0, 3.0))]).replace("     2.000", "     1e300")
    _raises(LandmarkError, lambda: parse_landmarks(text), "within 100000 mm", "1e+300")
    with pytest.raises(LandmarkError, match="within 100000 mm"):
        Landmarks({"Rt. ASIS": [0.0, -2e5, 0.0]})


def test_read_markers_of_malformed_json_values(tmp_path):
    path = tmp_path / "m.json"
    path.write_text('{"markers": {"head": "up there"}}')
    _raises(InputError, lambda: read_markers(path), "expected")


# --- outputs -------------------------------------------------------------------------------


def _markers():
    return MarkerSet.from_array(np.arange(39.0).reshape(13, 3), method="truth")


def test_write_markers_into_a_missing_folder(tmp_path):
    target = tmp_path / "absent" / "m.json"
    _raises(InputError, lambda: write_markers(target, _markers()), "no such folder", "absent")
    assert not (tmp_path / "absent").exists()


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda d: "", "an empty path"),
        (lambda d: d, "a directory"),
        (lambda d: d / "absent" / "out.json", "no such folder"),
        (lambda d: f"{d}/new/", "a directory"),
        (lambda d: d / "out.png", "end in .json, .csv"),
        (lambda d: _symlink(d / "real.json", d / "out.json"), "a symlink"),
        (lambda d: _fifo(d / "out.json"), "a FIFO"),
        (lambda d: _socket(d / "out.json"), "a socket"),
        (lambda d: "/dev/null", "a character device"),
        (lambda d: _file(d / "plain") / "out.json", "got a file"),
    ],
)
def test_check_output_path_refuses(tmp_path, make, needle):
    path = make(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    _raises(
        InputError,
        lambda: check_output_path(path, what="--out", suffixes=[".json", ".CSV"]),
        needle,
        "--out",
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_check_output_path_refuses_a_read_only_folder(tmp_path, monkeypatch):
    # the tests may run as root, for whom every folder is writable: ask os.access
    monkeypatch.setattr(gio.os, "access", lambda path, mode: False)
    _raises(InputError, lambda: check_output_path(tmp_path / "m.json"), "writable folder")


def test_check_output_path_accepts_new_and_existing_files(tmp_path):
    assert check_output_path(tmp_path / "m.JSON", suffixes=[".json"]) == tmp_path / "m.JSON"
    (tmp_path / "old.csv").write_text("x")
    assert check_output_path(str(tmp_path / "old.csv")) == tmp_path / "old.csv"


def _symlink(target, link):
    target.write_text("keep me")
    link.symlink_to(target)
    return link


def _fifo(path):
    os.mkfifo(path)
    return path


def _socket(path):
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(path))
    sock.close()
    return path


def _file(path):
    path.write_text("x")
    return path


WRITERS = {
    "markers": lambda path: write_markers(path, _markers()),
    "ply": lambda path: write_ply(path, POINTS),
    "landmarks": lambda path: write_landmarks(path, constructed_landmarks()[0]),
}


@pytest.mark.parametrize("writer", WRITERS)
def test_writers_leave_no_temporary_when_the_rename_fails(tmp_path, monkeypatch, writer):
    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(gio.os, "replace", fail)
    _raises(InputError, lambda: WRITERS[writer](tmp_path / "out.txt"), "No space left")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("writer", WRITERS)
def test_writers_never_follow_a_symlink(tmp_path, writer):
    link = _symlink(tmp_path / "real.txt", tmp_path / "out.txt")
    _raises(InputError, lambda: WRITERS[writer](link), "a symlink")
    assert (tmp_path / "real.txt").read_text() == "keep me" and link.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt", "real.txt"]


@pytest.mark.parametrize("writer", WRITERS)
def test_writers_replace_a_file_whole(tmp_path, writer):
    target = tmp_path / "out.txt"
    target.write_text("old")
    WRITERS[writer](target)
    assert target.read_bytes()[:3] != b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.txt"]


# --- valid files ---------------------------------------------------------------------------


def test_ply_header_over_64_kib(tmp_path):
    path = tmp_path / "long.ply"
    comments = [f"{i:05d} " + "c" * 100 for i in range(700)]
    header = _ply_header(40, "binary_little_endian", comments=comments).encode()
    assert len(header) > 65536
    path.write_bytes(header + POINTS.astype("<f4").tobytes())
    np.testing.assert_array_equal(read_scan(path).points, POINTS.astype("<f4"))


def test_xyz_with_comments_before_its_header(tmp_path):
    path = tmp_path / "c.xyz"
    path.write_text("# scanner export\n// units mm\n#\nX Y Z\n" + _rows(POINTS))
    np.testing.assert_array_equal(read_scan(path).points, POINTS)


def test_latin1_bytes_in_comments(tmp_path):
    text = "# Messung café \x85 Größe\n".encode("latin-1") + _rows(POINTS).encode()
    (tmp_path / "l.xyz").write_bytes(text)
    np.testing.assert_array_equal(read_scan(tmp_path / "l.xyz").points, POINTS)
    ply = _ply_header(40, "ascii", comments=["Größe 1,80 m"]).encode("latin-1")
    (tmp_path / "l.ply").write_bytes(ply + _rows(POINTS).encode())
    np.testing.assert_array_equal(read_scan(tmp_path / "l.ply").points, POINTS)


def test_quoted_csv_numbers(tmp_path):
    path = tmp_path / "q.csv"
    path.write_text('"x","y","z"\n' + _rows(POINTS, fmt='"{:.3f}"', sep=","))
    np.testing.assert_array_equal(read_scan(path).points, POINTS)


def test_semicolon_csv_with_decimal_commas(tmp_path):
    path = tmp_path / "de.csv"
    path.write_text("x;y;z\n" + _rows(POINTS, sep=";").replace(".", ","))
    np.testing.assert_array_equal(read_scan(path).points, POINTS)


def test_vertex_only_obj(tmp_path):
    path = tmp_path / "v.obj"
    path.write_text(
        "# points only\n" + "".join(f"v {x:.3f} {y:.3f} {z:.3f}\n" for x, y, z in POINTS)
    )
    np.testing.assert_array_equal(read_scan(path).points, POINTS)


def test_text_without_a_final_line_break(tmp_path):
    path = tmp_path / "end.xyz"
    path.write_text(_rows(POINTS).rstrip("\n"))
    np.testing.assert_array_equal(read_scan(path).points, POINTS)


def test_organized_pcd_drops_nan_rows(tmp_path):
    points = POINTS.copy()
    points[::4] = np.nan
    points[1, 2] = np.nan
    kept = np.isfinite(points).all(axis=1)
    header = _pcd_header(40, "binary", width=8, height=5).encode()
    (tmp_path / "org.pcd").write_bytes(header + points.astype("<f4").tobytes())
    scan = read_scan(tmp_path / "org.pcd")
    np.testing.assert_array_equal(scan.points, POINTS[kept].astype("<f4"))
    assert scan.metadata["dropped_nan_rows"] == 11
    (tmp_path / "org_ascii.pcd").write_text(
        _pcd_header(40, "ascii", width=8, height=5) + _rows(points)
    )
    scan = read_scan(tmp_path / "org_ascii.pcd")
    np.testing.assert_array_equal(scan.points, POINTS[kept])
    assert scan.metadata["dropped_nan_rows"] == 11


def test_pcd_with_padding_and_multi_count_fields(tmp_path):
    # PCL pads rows with fields named "_" and stores normals as one field of COUNT 3
    fields = "FIELDS x _ y z normal _\nSIZE 4 4 4 4 4 2\nTYPE F U F F F U\nCOUNT 1 1 1 1 3 1\n"
    row = np.dtype([("x", "<f4"), ("a", "<u4"), ("y", "<f4"), ("z", "<f4"),
                    ("n", "<f4", (3,)), ("b", "<u2")])  # fmt: skip
    data = np.zeros(40, dtype=row)
    data["x"], data["y"], data["z"] = POINTS.T
    data["a"], data["n"], data["b"] = 7, 0.5, 9
    header = _pcd_header(40, "binary", fields="VERSION .7\n" + fields)
    (tmp_path / "pcl.pcd").write_bytes(header.encode() + data.tobytes())
    np.testing.assert_array_equal(read_scan(tmp_path / "pcl.pcd").points, POINTS.astype("<f4"))
    text = "".join(f"{x:.3f} 7 {y:.3f} {z:.3f} 0.5 0.5 0.5 9\n" for x, y, z in POINTS)
    (tmp_path / "pcl_ascii.pcd").write_text(_pcd_header(40, "ascii", fields=fields) + text)
    np.testing.assert_array_equal(read_scan(tmp_path / "pcl_ascii.pcd").points, POINTS)


def test_compressed_pcd(tmp_path):
    path = tmp_path / "c.pcd"
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(POINTS))
    o3d.io.write_point_cloud(str(path), cloud, compressed=True)
    scan = read_scan(path)
    np.testing.assert_array_equal(scan.points, POINTS.astype("<f4"))
    assert scan.metadata["encoding"] == "binary_compressed"


def test_binary_ply_with_polygons_of_mixed_sizes_and_big_endian(tmp_path):
    header = _ply_header(4, "binary_big_endian", faces=2).encode()
    faces = struct.pack(">B3i", 3, 0, 1, 2) + struct.pack(">B4i", 4, 0, 1, 2, 3)
    path = tmp_path / "mixed.ply"
    path.write_bytes(header + POINTS[:4].astype(">f4").tobytes() + faces)
    scan = read_scan(path)
    np.testing.assert_array_equal(scan.points, POINTS[:4].astype(">f4"))
    assert scan.metadata["faces"] == 2
    path.write_bytes(header + POINTS[:4].astype(">f4").tobytes() + faces[:-1])
    _raises(ScanReadError, lambda: read_scan(path), "truncated file")


def test_compressed_npz_and_wide_npy(tmp_path):
    np.savez_compressed(tmp_path / "c.npz", other=np.zeros(2), points=POINTS)
    np.testing.assert_array_equal(read_scan(tmp_path / "c.npz").points, POINTS)
    np.save(tmp_path / "w.npy", np.asfortranarray(np.c_[POINTS, POINTS[:, :1]]).astype(">f4"))
    np.testing.assert_array_equal(read_scan(tmp_path / "w.npy").points, POINTS.astype("f4"))


def test_off_vertices_checked_against_counts(tmp_path):
    path = tmp_path / "t.off"
    faces = "".join("3 " + " ".join(map(str, f)) + "\n" for f in _tetrahedron_faces())
    path.write_text("OFF\n# tetrahedron\n4 4 6\n" + _rows(POINTS[:4]) + faces)
    np.testing.assert_array_equal(read_scan(path).points, POINTS[:4])
    path.write_text("OFF\n5 4 6\n" + _rows(POINTS[:4]) + faces)
    _raises(ScanReadError, lambda: read_scan(path), "expected 9 data lines", "5 vertices")


def test_landmarks_in_metres_are_converted_with_a_note(tmp_path):
    landmarks, _ = constructed_landmarks()
    rows = [(name, np.array(xyz) / 1000) for name, xyz in landmarks.items()]
    path = tmp_path / "m.lnd"
    path.write_text(
        "SUBJECT_ID = 9\nAUX =\n"
        + "".join(
            f"{i} 0 1 0.0 {x:.6f} {y:.6f} {z:.6f} {name}\n"
            for i, (name, (x, y, z)) in enumerate(rows, start=1)
        )
        + "END =\n"
    )
    read = read_landmarks(path)
    for name, xyz in landmarks.items():
        np.testing.assert_allclose(read.points[name], xyz, atol=1e-9)
    assert len(read.notes) == 1 and "metres" in read.notes[0] and "lines 3-" in read.notes[0]
    # the same landmarks in mm: no conversion, no note
    assert read_landmarks(write_landmarks(tmp_path / "mm.lnd", landmarks)).notes == []
