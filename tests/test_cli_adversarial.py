"""The geomark command on bad input: exit 2, one line on stderr, nothing else.

Every case builds its bad input in ``tmp_path/in`` and runs the command in
this process (``geomark.cli.main``; ``capfd`` also catches what C++ libraries
print on the file descriptors), with ``--out``/``--plot`` pointing into
``tmp_path/out`` where the command takes them: that folder must be left as
it was - no result, no temporary file. A few cases run ``python -m geomark``
for what only a real process shows (signals, a closed pipe).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from generic import SAMPLES, constructed_landmarks, run_main

import geomark
from geomark import cli
from geomark.io import Scan, write_landmarks, write_ply
from geomark.synth.procedural import make_body

# --- input makers: each writes files under ``d`` and returns the bad input's path --------


def _body(n=5000, rng=0):
    return make_body(n, rng=rng).points


def _ply(d, header_lines, body=b"", name="scan.ply"):
    path = d / name
    path.write_bytes(("\n".join(["ply", *header_lines, "end_header"]) + "\n").encode() + body)
    return path


def _xyz_header(kind="float", props="xyz", count=5000, fmt="binary_little_endian 1.0"):
    return [f"format {fmt}", f"element vertex {count}"] + [f"property {kind} {p}" for p in props]


def _truncated_ply(d, *, binary=True):
    path = write_ply(d / "scan.ply", _body(), binary=binary)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    return path


def _points_file(d, points, name="scan.ply"):
    return write_ply(d / name, np.asarray(points, dtype=np.float64), dtype=np.float64)


def _text(d, name, text):
    path = d / name
    path.write_text(text)
    return path


def _bytes(d, name, data):
    path = d / name
    path.write_bytes(data)
    return path


def _garbage(d, name, size=4000):
    return _bytes(d, name, np.random.default_rng(0).bytes(size))


def _npy(d, array, name="scan.npy"):
    np.save(d / name, array, allow_pickle=True)
    return d / name


def _npz(d, name="scan.npz", **arrays):
    np.savez(d / name, **arrays)
    return d / name


def _pcd(d, n_declared, rows, data="ascii"):
    header = (
        "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {n_declared}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n_declared}\n"
        f"DATA {data}\n"
    )
    return _text(d, "scan.pcd", header + rows)


def _rows(points):
    return "\n".join(" ".join(f"{v:.3f}" for v in p) for p in points) + "\n"


def _npz_truncated(d):
    path = _npz(d, points=_body())
    data = path.read_bytes()
    return _bytes(d, "cut.npz", data[: len(data) // 2])


def _npz_object(d):
    path = d / "scan.npz"
    with zipfile.ZipFile(path, "w") as z, z.open("points.npy", "w") as f:
        np.lib.format.write_array(f, np.array([object()] * 3, dtype=object), allow_pickle=True)
    return path


def _fifo(d, name):
    os.mkfifo(d / name)
    return d / name


def _cube(d):
    return _points_file(d, np.random.default_rng(0).uniform(0, 1000, (5000, 3)))


def _plane(d):
    r = np.random.default_rng(0)
    return _points_file(d, np.c_[r.uniform(0, [1800, 500], (5000, 2)), r.normal(0, 0.5, 5000)])


def _line(d):
    r = np.random.default_rng(0)
    return _points_file(d, np.c_[r.normal(0, 1, (5000, 2)), r.uniform(0, 1700, 5000)])


def _two_people(d):
    a, b = _body(20_000, 0), _body(20_000, 1)
    return _points_file(d, np.vstack([a, b + [900.0, 0.0, 0.0]]))


def _cut(d, low, high):
    points = _body(20_000)
    keep = (points[:, 2] >= low) & (points[:, 2] <= high)
    return _points_file(d, points[keep])


def _lnd(d, landmarks=None, name="s.lnd"):
    if landmarks is None:
        landmarks, _ = constructed_landmarks()
    return write_landmarks(d / name, landmarks, subject_id="7")


def _lnd_edit(d, edit):
    """A valid .lnd file with ``edit(lines)`` applied to its landmark lines."""
    path = _lnd(d)
    lines = path.read_text().splitlines()
    start = lines.index("AUX =") + 1
    end = lines.index("END =")
    body = edit(lines[start:end])
    path.write_text("\n".join(lines[:start] + body + lines[end:]) + "\n")
    return path


def _lnd_value(name, value):
    def edit(lines):
        return [
            line if not line.endswith(name) else line.replace(line.split()[4], value, 1)
            for line in lines
        ]

    return edit


def _lnd_duplicate(name, value):
    """A second line for landmark ``name``, with x = ``value``."""

    def edit(lines):
        return lines + _lnd_value(name, value)([x for x in lines if x.endswith(name)])

    return edit


def _lnd_all_not_found(lines):
    return [" ".join(x.split()[:2] + ["-999", "0.0"] + ["-999"] * 3 + x.split()[7:]) for x in lines]


def _lnd_scaled(d, factor):
    landmarks, _ = constructed_landmarks()
    return _lnd(d, {k: np.multiply(v, factor) for k, v in landmarks.items()})


def _marker_json(d, edit, name="truth.json"):
    data = json.loads((SAMPLES / "subject_001.json").read_text())["truth"]
    edit(data)
    return _text(d, name, json.dumps(data))


def _set(key, value):
    def edit(data):
        data[key] = value

    return edit


def _set_marker(name, value):
    def edit(data):
        data["markers"][name] = value

    return edit


def _drop_marker(name):
    def edit(data):
        del data["markers"][name]

    return edit


def _dangling(d):
    (d / "link").symlink_to(d / "nowhere")
    return d / "link"


def _symlink(d, target_name, name):
    target = d / target_name
    target.write_text("")
    (d / name).symlink_to(target)
    return d / name


# --- the cases ---------------------------------------------------------------------------

SCAN = str(SAMPLES / "subject_001.ply")

#: name -> (make(in_dir) -> the bad scan's path, key phrase of the error line).
BAD_SCANS = {
    "missing": (lambda d: d / "none.ply", "no such file"),
    "directory": (lambda d: (d / "dir.ply").mkdir() or d / "dir.ply", "a directory"),
    "empty_ply": (lambda d: _bytes(d, "scan.ply", b""), "empty file"),
    "fifo": (lambda d: _fifo(d, "scan.ply"), "FIFO"),
    "garbage_ply": (lambda d: _garbage(d, "scan.ply"), "starting with 'ply'"),
    "truncated_binary_ply": (_truncated_ply, "truncated"),
    "truncated_ascii_ply": (lambda d: _truncated_ply(d, binary=False), "truncated"),
    "ply_no_vertices": (lambda d: _ply(d, _xyz_header(count=0)), "vertices"),
    "ply_count_not_a_number": (lambda d: _ply(d, _xyz_header(count="many")), "vertex"),
    "ply_negative_count": (lambda d: _ply(d, _xyz_header(count=-5)), "vertex"),
    "ply_no_end_header": (
        lambda d: _bytes(d, "scan.ply", b"ply\nformat ascii 1.0\n" * 50),
        "end_header",
    ),
    "ply_huge_header_no_end": (
        lambda d: _bytes(d, "scan.ply", b"ply\n" + b"comment " + b"x" * 200_000 + b"\n"),
        "end_header",
    ),
    "ply_without_z": (
        lambda d: _ply(d, _xyz_header(props="xy"), _body()[:, :2].astype("<f4").tobytes()),
        "z",
    ),
    "ply_unknown_format": (
        lambda d: _ply(d, _xyz_header(fmt="zipped 1.0"), _body().astype("<f4").tobytes()),
        "format",
    ),
    "ply_ascii_words": (
        lambda d: _ply(d, _xyz_header(fmt="ascii 1.0", count=3), b"a b c\nd e f\ng h i\n"),
        "ply",
    ),
    "ply_inf": (
        lambda d: _ply(
            d,
            _xyz_header(),
            np.where(np.arange(5000)[:, None] % 7 == 0, np.inf, _body()).astype("<f4").tobytes(),
        ),
        "inf",
    ),
    "ply_uchar_coordinates": (
        lambda d: _ply(d, _xyz_header(kind="uchar"), np.full((5000, 3), 7, "u1").tobytes()),
        "one position",
    ),
    "pcd_garbage": (lambda d: _garbage(d, "scan.pcd"), "pcd"),
    "pcd_truncated": (lambda d: _pcd(d, 5000, _rows(_body()[:100])), "5000"),
    "pcd_words": (lambda d: _pcd(d, 3, "a b c\nd e f\ng h i\n"), "pcd"),
    "xyz_words": (lambda d: _text(d, "scan.xyz", "hello world\nthis is not\na cloud\n"), "rows"),
    "xyz_binary": (lambda d: _garbage(d, "scan.xyz"), "binary"),
    "xyz_two_columns": (lambda d: _text(d, "scan.xyz", _rows(_body()[:, :2])), "3 numbers"),
    "xyz_ragged": (
        lambda d: _text(d, "scan.xyz", _rows(_body()) + "1 2\n" + _rows(_body()[:9])),
        "line 5001",
    ),
    "xyz_inf_rows": (lambda d: _text(d, "scan.xyz", _rows(_body()) + "1 inf 3\n"), "inf"),
    "xyz_header_only": (lambda d: _text(d, "scan.xyz", "x y z\n"), "rows"),
    "xyz_five_points": (lambda d: _text(d, "scan.xyz", _rows(_body()[:5])), "1000"),
    "npy_garbage": (lambda d: _garbage(d, "scan.npy"), "NumPy"),
    "npy_truncated": (
        lambda d: _bytes(d, "scan.npy", _npy(d, _body(), "full.npy").read_bytes()[:3000]),
        "npy",
    ),
    "npy_pickled_objects": (
        lambda d: _npy(d, np.array([object()] * 3, dtype=object)),
        "npy",
    ),
    "npy_1d": (lambda d: _npy(d, np.arange(30.0)), "shape"),
    "npy_strings": (lambda d: _npy(d, np.full((5000, 3), "abc")), "numeric"),
    "npy_complex": (lambda d: _npy(d, _body() + 1j), "complex"),
    "npy_zero_rows": (lambda d: _npy(d, np.zeros((0, 3))), "none"),
    "npy_all_nan": (lambda d: _npy(d, np.full((5000, 3), np.nan)), "NaN"),
    "npz_empty": (lambda d: _npz(d), "archive"),
    "npz_truncated": (_npz_truncated, "npz"),
    "npz_object_member": (_npz_object, "npz"),
    "npz_two_arrays_none_named_points": (
        lambda d: _npz(d, reference=_body(rng=1) + [0.0, 500.0, 0.0], scan=_body()),
        "'points'",
    ),
    "npz_points_2_columns": (lambda d: _npz(d, points=_body()[:, :2]), "shape"),
    "obj_words": (lambda d: _text(d, "scan.obj", "hello\nworld\n"), "vertex"),
    "obj_binary": (lambda d: _garbage(d, "scan.obj"), "binary"),
    "obj_two_coordinates": (lambda d: _text(d, "scan.obj", "v 1 2\n" * 2000), "v x y z"),
    "obj_inf_vertex": (
        lambda d: _text(
            d, "scan.obj", "v inf 0 0\n" + "".join(f"v {x} {y} {z}\n" for x, y, z in _body())
        ),
        "inf",
    ),
    "stl_truncated": (
        lambda d: _bytes(d, "scan.stl", b"\0" * 80 + (1000).to_bytes(4, "little")),
        "truncated",
    ),
    "off_truncated": (lambda d: _text(d, "scan.off", "OFF\n10 0\n1 2\n"), "truncated"),
    "unknown_suffix": (lambda d: _text(d, "scan.las", "LASF"), "suffix"),
    "no_suffix": (lambda d: _text(d, "scan", "1 2 3\n"), "suffix"),
    # clouds that read well but are not a standing person
    "cube": (_cube, "longer than it is broad"),
    "plane": (_plane, "depth"),
    "line": (_line, "depth"),
    "kilometres": (lambda d: _points_file(d, _body() * 1e-6), "kilometres"),
    "inches": (lambda d: _points_file(d, _body() / 25.4), "long axis"),
    "micrometres": (lambda d: _points_file(d, _body() * 1000.0), "long axis"),
    "few_points": (lambda d: _points_file(d, _body()[:500]), "1000"),
    "one_point_repeated": (lambda d: _points_file(d, np.ones((5000, 3))), "one position"),
    "astronomical": (lambda d: _points_file(d, _body() * 1e300), "no unit"),
    "two_people": (_two_people, "two people"),
    "legs_only": (lambda d: _cut(d, 0.0, 900.0), "expected"),
    "no_head": (lambda d: _cut(d, 0.0, 1450.0), "head"),
}

#: Cases that still fail because of a known bug: name -> (owner, symptom). Strict
#: xfails: each starts failing loudly once the fix lands, to be removed here.
NEEDS_FIX = {}


def _xfail(name):
    if name not in NEEDS_FIX:
        return ()
    owner, symptom = NEEDS_FIX[name]
    return (pytest.mark.xfail(strict=True, reason=f"needs {owner} fix: {symptom}"),)


def _scan_cases(command):
    return [
        pytest.param(name, make, phrase, id=f"{command}-{name}", marks=_xfail(f"{command}-{name}"))
        for name, (make, phrase) in BAD_SCANS.items()
    ]


def assert_one_error_line(code, out, err, phrase):
    assert code == 2, err
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("geomark: error: "), err
    assert phrase.lower() in lines[0].lower()


@pytest.fixture
def dirs(tmp_path):
    (tmp_path / "in").mkdir()
    (tmp_path / "out").mkdir()
    return tmp_path / "in", tmp_path / "out"


def _listing(folder):
    return sorted(p.name for p in folder.iterdir())


@pytest.mark.parametrize(("name", "make", "phrase"), _scan_cases("info"))
def test_info_refuses_a_bad_scan(capfd, dirs, name, make, phrase):
    path = make(dirs[0])
    assert_one_error_line(*run_main(capfd, ["info", path]), phrase)


@pytest.mark.parametrize(("name", "make", "phrase"), _scan_cases("estimate"))
def test_estimate_refuses_a_bad_scan_and_writes_nothing(capfd, dirs, name, make, phrase):
    path = make(dirs[0])
    out = dirs[1]
    argv = ["estimate", path, "--out", out / "m.json", "--plot", out / "p.png"]
    assert_one_error_line(*run_main(capfd, argv), phrase)
    assert _listing(out) == []


#: Bad landmark files: name -> (make(in_dir) -> path, key phrase).
BAD_LANDMARKS = {
    "missing": (lambda d: d / "none.lnd", "no such file"),
    "directory": (lambda d: (d / "dir.lnd").mkdir() or d / "dir.lnd", "a directory"),
    "empty": (lambda d: _bytes(d, "s.lnd", b""), "empty"),
    "binary": (lambda d: _garbage(d, "s.lnd"), "binary"),
    "no_block": (lambda d: _text(d, "s.lnd", "SUBJECT_ID = 1\nnothing here\n"), "AUX"),
    "no_end": (lambda d: _text(d, "s.lnd", _lnd(d).read_text().replace("END =", "")), "END"),
    "short_line": (lambda d: _lnd_edit(d, lambda lines: lines + ["1 0 1"]), "line"),
    "words": (lambda d: _lnd_edit(d, lambda lines: lines + ["a b c d e f g Rt. Tibiale"]), "line"),
    "no_name": (lambda d: _lnd_edit(d, lambda lines: lines + ["1 0 1 0 1 2 3"]), "name"),
    "nan_coordinate": (lambda d: _lnd_edit(d, _lnd_value("Lt. ASIS", "nan")), "Lt. ASIS"),
    "inf_coordinate": (lambda d: _lnd_edit(d, _lnd_value("Rt. Tragion", "inf")), "Rt. Tragion"),
    "huge_coordinate": (
        lambda d: _lnd_edit(d, _lnd_value("Rt. Acromion", "1e300")),
        "Rt. Acromion",
    ),
    "duplicate_landmark": (lambda d: _lnd_edit(d, _lnd_duplicate("Lt. ASIS", "555.0")), "Lt. ASIS"),
    "landmark_missing": (
        lambda d: _lnd(
            d, {k: v for k, v in constructed_landmarks()[0].items() if k != "Lt. Tragion"}
        ),
        "Lt. Tragion (for head)",
    ),
    "all_not_found": (lambda d: _lnd_edit(d, _lnd_all_not_found), "missing"),
    "same_asis": (
        lambda d: _lnd(
            d, constructed_landmarks()[0] | {"Rt. ASIS": constructed_landmarks()[0]["Lt. ASIS"]}
        ),
        "ASIS",
    ),
}

#: Bad --truth files for estimate (three bad landmark files are run too): name -> (make, phrase).
BAD_TRUTH_FILES = {
    "not_json": (lambda d: _text(d, "truth.json", "{not json"), "JSON"),
    "binary_json": (lambda d: _garbage(d, "truth.json"), "JSON"),
    "json_list": (lambda d: _text(d, "truth.json", "[1, 2, 3]"), "'markers' object"),
    "json_missing_marker": (lambda d: _marker_json(d, _drop_marker("left_knee")), "left_knee"),
    "json_two_coordinates": (
        lambda d: _marker_json(d, _set_marker("head", [1, 2])),
        "3 coordinates",
    ),
    "json_text_coordinates": (
        lambda d: _marker_json(d, _set_marker("head", ["a", "b", "c"])),
        "head",
    ),
    "json_bad_units": (lambda d: _marker_json(d, _set("units", "furlong")), "units"),
    "json_flags_not_a_mapping": (lambda d: _marker_json(d, _set("flags", 5)), "flags"),
    "json_directory": (lambda d: (d / "t.json").mkdir() or d / "t.json", "JSON"),
    "json_missing": (lambda d: d / "none.json", "JSON"),
    "csv_columns": (lambda d: _text(d, "truth.csv", "a,b\n1,2\n"), "CSV columns"),
}


def _cases(table, prefix):
    return [
        pytest.param(make, phrase, id=f"{prefix}-{name}", marks=_xfail(f"{prefix}-{name}"))
        for name, (make, phrase) in table.items()
    ]


@pytest.mark.parametrize(("make", "phrase"), _cases(BAD_LANDMARKS, "truth"))
def test_truth_refuses_a_bad_landmark_file_and_writes_nothing(capfd, dirs, make, phrase):
    path = make(dirs[0])
    argv = ["truth", path, "--out", dirs[1] / "t.json"]
    assert_one_error_line(*run_main(capfd, argv), phrase)
    assert _listing(dirs[1]) == []


@pytest.mark.parametrize(
    ("make", "phrase"),
    _cases(BAD_TRUTH_FILES, "estimate-truth")
    + _cases(
        {k: BAD_LANDMARKS[k] for k in ("binary", "nan_coordinate")},
        "estimate-truth-lnd",
    ),
)
def test_estimate_refuses_a_bad_truth_file_and_writes_nothing(capfd, dirs, make, phrase):
    path = make(dirs[0])
    argv = [
        "estimate",
        SCAN,
        "--truth",
        path,
        "--out",
        dirs[1] / "m.json",
        "--plot",
        dirs[1] / "p.png",
    ]
    assert_one_error_line(*run_main(capfd, argv), phrase)
    assert _listing(dirs[1]) == []


def _text_scan(d):
    return _text(d, "scan.csv", _rows(_body()))


#: Bad command lines that argparse accepts: name -> (argv(in_dir, out_dir), key phrase).
BAD_OPTIONS = {
    # checked first: the scan is not even read
    "unknown_method": (
        lambda i, o: ["estimate", i / "absent.ply", "--method", "nope"],
        f"expected --method one of {', '.join(geomark.METHODS)}, got 'nope'",
    ),
    "out_empty": (lambda i, o: ["estimate", SCAN, "--out", ""], "empty path"),
    "out_directory": (lambda i, o: ["estimate", SCAN, "--out", o], "directory"),
    "out_no_folder": (lambda i, o: ["estimate", SCAN, "--out", o / "no" / "m.json"], "folder"),
    "out_suffix": (lambda i, o: ["estimate", SCAN, "--out", o / "m.txt"], ".json"),
    "out_symlink": (
        lambda i, o: ["estimate", SCAN, "--out", _symlink(o, "t.json", "m.json")],
        "symlink",
    ),
    "out_fifo": (lambda i, o: ["estimate", SCAN, "--out", _fifo(o, "m.json")], "regular file"),
    "out_is_the_scan": (
        lambda i, o: ["estimate", _text_scan(o), "--out", o / "scan.csv"],
        "new file",
    ),
    "out_is_the_truth": (
        lambda i, o: [
            "estimate",
            SCAN,
            "--truth",
            _marker_json(o, _set("units", "mm"), "t.json"),
            "--out",
            o / "t.json",
        ],
        "new file",
    ),
    "plot_empty": (
        lambda i, o: ["estimate", SCAN, "--out", o / "m.json", "--plot", ""],
        "empty path",
    ),
    "plot_suffix": (
        lambda i, o: ["estimate", SCAN, "--out", o / "m.json", "--plot", o / "p.xyz"],
        ".png",
    ),
    "plot_directory": (lambda i, o: ["estimate", SCAN, "--plot", o], "directory"),
    "plot_no_folder": (lambda i, o: ["estimate", SCAN, "--plot", o / "no" / "p.png"], "folder"),
    "truth_out_suffix": (lambda i, o: ["truth", _lnd(i), "--out", o / "t.ply"], ".json"),
    "truth_out_empty": (lambda i, o: ["truth", _lnd(i), "--out", ""], "empty path"),
    "synth_out_empty": (lambda i, o: ["synth", "--n", "1", "--out", ""], "''"),
    "synth_out_a_file": (
        lambda i, o: ["synth", "--n", "1", "--out", _text(i, "f", "")],
        "existing file",
    ),
    "synth_out_dangling_link": (
        lambda i, o: ["synth", "--n", "1", "--out", _dangling(i)],
        "existing file",
    ),
    "synth_out_under_a_file": (
        lambda i, o: ["synth", "--n", "1", "--out", _text(i, "f", "") / "sub"],
        "is a file",
    ),
}


@pytest.mark.parametrize(("argv", "phrase"), _cases(BAD_OPTIONS, "option"))
def test_bad_options_are_refused_before_any_work(capfd, dirs, argv, phrase):
    argv = argv(*dirs)
    before = _listing(dirs[1])
    assert_one_error_line(*run_main(capfd, argv), phrase)
    assert _listing(dirs[1]) == before


#: Command lines argparse refuses (exit 2 after its usage line): name -> argv(out_dir).
USAGE_ERRORS = {
    "no_command": lambda o: [],
    "unknown_command": lambda o: ["frobnicate"],
    "no_scan": lambda o: ["estimate"],
    "rng_negative": lambda o: ["estimate", SCAN, "--rng", "-1", "--out", o / "m.json"],
    "rng_fraction": lambda o: ["estimate", SCAN, "--rng", "1.5"],
    "units_unknown": lambda o: ["info", SCAN, "--units", "furlong"],
    "synth_n_zero": lambda o: ["synth", "--n", "0", "--out", o / "s"],
    "synth_n_negative": lambda o: ["synth", "--n", "-3", "--out", o / "s"],
    "synth_jobs_zero": lambda o: ["synth", "--jobs", "0", "--out", o / "s"],
    "synth_seed_negative": lambda o: ["synth", "--seed", "-1", "--out", o / "s"],
}


@pytest.mark.parametrize("argv", USAGE_ERRORS.values(), ids=USAGE_ERRORS)
def test_usage_errors_exit_2_with_the_usage_line(capfd, dirs, argv):
    code, out, err = run_main(capfd, argv(dirs[1]))
    lines = err.splitlines()
    assert code == 2 and out == ""
    assert lines[0].startswith("usage: geomark") and "error:" in lines[-1], err
    assert "Traceback" not in err and _listing(dirs[1]) == []


# --- failures half-way, interrupts, closed pipes ------------------------------------------


@pytest.fixture
def quick_estimate(monkeypatch):
    """Make estimate_markers return subject_001's truth at once (stages unused when the
    figure is stubbed too)."""
    from geomark import MarkerSet
    from geomark import estimate as estimate_module

    truth = json.loads((SAMPLES / "subject_001.json").read_text())["truth"]
    monkeypatch.setattr(
        estimate_module,
        "estimate_markers",
        lambda scan, **kw: (MarkerSet.from_dict(truth), {}),
    )


def _failing_plot(error):
    def plot_stages(stages, *, truth=None, path=None):
        path.write_bytes(b"half a figure")
        raise error

    return plot_stages


def test_a_figure_that_fails_leaves_no_marker_file(capfd, dirs, monkeypatch, quick_estimate):
    from geomark import viz

    monkeypatch.setattr(viz, "plot_stages", _failing_plot(OSError(28, "No space left on device")))
    out = dirs[1]
    argv = ["estimate", SCAN, "--out", out / "m.json", "--plot", out / "p.png"]
    assert_one_error_line(*run_main(capfd, argv), "No space left on device")
    assert _listing(out) == []


def test_a_marker_file_that_fails_leaves_no_figure(capfd, dirs, monkeypatch, quick_estimate):
    from geomark import io, viz

    def write_markers(path, markers):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(viz, "plot_stages", lambda stages, truth=None, path=None: path.touch())
    monkeypatch.setattr(io, "write_markers", write_markers)
    out = dirs[1]
    argv = ["estimate", SCAN, "--out", out / "m.csv", "--plot", out / "p.pdf"]
    assert_one_error_line(*run_main(capfd, argv), "--out")
    assert _listing(out) == []


def test_an_interrupt_while_drawing_exits_130_and_leaves_nothing(
    capfd, dirs, monkeypatch, quick_estimate
):
    from geomark import viz

    monkeypatch.setattr(viz, "plot_stages", _failing_plot(KeyboardInterrupt()))
    out = dirs[1]
    code, stdout, err = run_main(
        capfd, ["estimate", SCAN, "--out", out / "m.json", "--plot", out / "p.png"]
    )
    assert (code, stdout, err) == (130, "", "geomark: interrupted\n")
    assert _listing(out) == []


def test_an_internal_error_is_one_line_exit_3(capfd, monkeypatch, quick_estimate):
    from geomark import estimate as estimate_module

    def broken(scan, **kw):
        raise RuntimeError("first line\nsecond line")

    monkeypatch.setattr(estimate_module, "estimate_markers", broken)
    code, out, err = run_main(capfd, ["estimate", SCAN])
    assert code == 3 and out == ""
    assert err.startswith("geomark: internal error: RuntimeError: first line second line (")
    assert err.count("\n") == 1 and "GEOMARK_DEBUG=1" in err


def _python(code, *args, **kwargs):
    return subprocess.run(
        [sys.executable, "-c", code, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=120,
        **kwargs,
    )


def test_ctrl_c_in_a_real_process_exits_130_with_one_line(dirs):
    # the command signals itself half-way, where a user's Ctrl-C would land;
    # Python's own Ctrl-C handler is set first, since a process started from
    # a background job inherits SIGINT ignored and then Python keeps it so
    code = (
        "import os, signal, sys\n"
        "signal.signal(signal.SIGINT, signal.default_int_handler)\n"
        "import geomark.truth, geomark.cli\n"
        "geomark.truth.truth_markers = lambda *a, **k: os.kill(os.getpid(), signal.SIGINT)\n"
        "sys.exit(geomark.cli.main(['truth', sys.argv[1], '--out', sys.argv[2]]))\n"
    )
    proc = _python(code, _lnd(dirs[0]), dirs[1] / "t.json")
    assert (proc.returncode, proc.stdout, proc.stderr) == (130, "", "geomark: interrupted\n")
    assert _listing(dirs[1]) == []


def test_log_records_in_a_real_process_stay_off_stderr():
    # outside pytest no logging handler is set up: Python's "last resort" would
    # print matplotlib's "The PostScript backend does not support transparency"
    code = (
        "import logging, sys\n"
        "import geomark.io, geomark.cli\n"
        "def read_scan(path, units=None):\n"
        "    logging.getLogger('matplotlib').warning('no transparency')\n"
        "    raise geomark.ScanReadError('expected a scan, got a bad one')\n"
        "geomark.io.read_scan = read_scan\n"
        "sys.exit(geomark.cli.main(['info', 'x.ply']))\n"
    )
    proc = _python(code)
    assert (proc.returncode, proc.stdout) == (2, "")
    assert proc.stderr == "geomark: error: expected a scan, got a bad one\n"


def test_a_closed_stdout_stops_quietly(dirs):
    read, write = os.pipe()
    os.close(read)  # the reader is gone before geomark writes: `geomark truth s.lnd | head -0`
    proc = subprocess.run(
        [sys.executable, "-m", "geomark", "truth", str(_lnd(dirs[0]))],
        stdout=write,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
    )
    os.close(write)
    assert (proc.returncode, proc.stderr) == (141, "")


def test_a_bad_scan_in_a_real_process_gives_one_line(dirs):
    # RPly (inside Open3D) prints "Invalid file format" from C; only geomark's line shows
    path = BAD_SCANS["ply_unknown_format"][0](dirs[0])
    proc = subprocess.run(
        [sys.executable, "-m", "geomark", "info", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("geomark: error: ")


# --- what works ----------------------------------------------------------------------------


def test_estimate_writes_the_marker_file_and_the_figure_and_nothing_else(capfd, dirs):
    out = dirs[1]
    code, stdout, err = run_main(
        capfd, ["estimate", SCAN, "--out", out / "m.csv", "--plot", out / "p.svg"]
    )
    assert (code, err) == (0, "")
    assert _listing(out) == ["m.csv", "p.svg"]
    printed = json.loads(stdout)
    rows = (out / "m.csv").read_text().splitlines()
    assert rows[0] == "marker,x,y,z,flags" and len(rows) == 14
    assert [float(v) for v in rows[1].split(",")[1:4]] == pytest.approx(
        printed["markers"]["head"], abs=1e-3
    )
    assert b"<svg" in (out / "p.svg").read_bytes()[:2000]


def test_plot_suffixes_are_formats_matplotlib_writes():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    supported = FigureCanvasAgg.get_supported_filetypes()
    assert {s.lstrip(".") for s in cli.PLOT_SUFFIXES} <= set(supported)
    assert {".png", ".pdf", ".svg"} <= set(cli.PLOT_SUFFIXES)


def test_version(capfd):
    code, out, err = run_main(capfd, ["--version"])
    assert (code, out, err) == (0, f"geomark {geomark.__version__}\n", "")


def test_methods_lists_every_registered_method(capfd):
    code, out, err = run_main(capfd, ["methods"])
    assert (code, err) == (0, "")
    assert [line.split()[0] for line in out.splitlines()] == list(geomark.METHODS)
    for line, entry in zip(out.splitlines(), geomark.METHODS.values()):
        assert line.endswith(getattr(entry, "description", "").strip() or line.split()[0])


def test_estimate_help_names_the_methods(capfd):
    code, out, _ = run_main(capfd, ["estimate", "--help"])
    assert code == 0
    assert all(name in " ".join(out.split()) for name in geomark.METHODS)


def test_info_reports_the_nan_rows_the_reader_dropped(capfd, dirs):
    points = _body(20_000)
    points = np.insert(points, np.arange(0, 20_000, 80), np.nan, axis=0)  # 250 missing returns
    path = _ply(
        dirs[0], _xyz_header(kind="double", count=len(points)), points.astype("<f8").tobytes()
    )
    code, out, err = run_main(capfd, ["info", path, "--json"])
    assert (code, err) == (0, "")
    info = json.loads(out)
    assert (info["points"], info["dropped_nan_rows"]) == (20_000, 250)
    code, out, err = run_main(capfd, ["info", path])
    assert (code, err) == (0, "") and "dropped NaN    250 rows" in out
    # an estimate says so on stderr, as a note, and still answers
    code, out, err = run_main(capfd, ["estimate", path, "--rng", "0"])
    assert code == 0 and len(json.loads(out)["markers"]) == 13
    assert err.strip() == (
        f"geomark: note: dropped 250 rows with NaN coordinates (missing returns) of 20,250 "
        f"in {path.name}"
    )


def test_synth_passes_its_options_on_and_shows_no_bar_off_a_terminal(capfd, dirs, monkeypatch):
    import geomark.synth
    from geomark import errors

    calls = []

    def generate_population(n, out_dir, **kwargs):
        calls.append((n, out_dir, kwargs))
        return [{}] * n

    monkeypatch.setattr(errors, "require", lambda module, extra: None)
    monkeypatch.setattr(geomark.synth, "generate_population", generate_population)
    out = dirs[1] / "new" / "pop"
    argv = ["synth", "--n", "3", "--out", out, "--seed", "7", "--jobs", "2", "--site", "italy"]
    code, stdout, err = run_main(capfd, argv)
    assert (code, stdout, err) == (0, f"wrote 3 subjects to {out}\n", "")
    kwargs = {
        "seed": 7,
        "site": "italy",
        "scanner": None,  # the population's
        "n_jobs": 2,
        "progress": False,
        "population": "caesar",
    }
    assert calls == [(3, out, kwargs)]


def test_a_closed_stderr_keeps_errors_off_stdout(dirs):
    proc = subprocess.run(
        [sys.executable, "-m", "geomark", "info", str(dirs[0] / "absent.ply")],
        stdout=subprocess.PIPE,
        text=True,
        timeout=120,
        preexec_fn=lambda: os.close(2),
    )
    assert (proc.returncode, proc.stdout) == (2, "")


def _noisy_reader(result):
    """A read_scan that chatters the ways libraries do, then returns or raises ``result``."""
    import logging
    import warnings

    def read_scan(path, units=None):
        logging.getLogger("matplotlib").warning("backend does not support transparency")
        warnings.warn("Mean of empty slice", RuntimeWarning, stacklevel=1)
        os.write(1, b"[Open3D WARNING] from C++ on stdout\n")
        os.write(2, b"RPly: Invalid file format\n")
        if isinstance(result, Exception):
            raise result
        return result

    return read_scan


@pytest.mark.parametrize("fails", [True, False], ids=["error", "success"])
def test_library_chatter_never_reaches_the_terminal(capfd, monkeypatch, fails):
    from geomark import io
    from geomark.errors import ScanReadError

    scan = Scan(_body(20_000), name="body.ply")
    result = ScanReadError("expected a scan, got a bad one") if fails else scan
    monkeypatch.setattr(io, "read_scan", _noisy_reader(result))
    code, out, err = run_main(capfd, ["info", "body.ply", "--json"])
    if fails:
        assert (code, out, err) == (2, "", "geomark: error: expected a scan, got a bad one\n")
    else:
        assert (code, err) == (0, "") and json.loads(out)["points"] == 20_000


def test_landmarks_in_metres_are_converted_with_a_note(capfd, dirs):
    # a .lnd in metres is read as what it is, and the command says so
    path = _lnd_scaled(dirs[0], 0.001)
    code, out, err = run_main(capfd, ["truth", path])
    assert code == 0
    head = json.loads(out)["markers"]["head"]
    assert head == pytest.approx(constructed_landmarks()[1]["head"], abs=0.01)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("geomark: note:") and "metres" in lines[0]
