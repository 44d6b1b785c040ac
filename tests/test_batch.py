"""geomark.batch and ``geomark batch``: process pool and a real Dask LocalCluster.

Faults are staged with flag files beside a scan, read by :func:`faulty_estimate`
(which the workers import from this module): ``<stem>.die`` makes the worker
process exit the first time it reaches that scan, ``<stem>.hang`` makes the
scan sleep far beyond the timeout.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from generic import run_cli

from geomark import estimate_markers
from geomark.batch import LOOPBACK_HTTP, SETTINGS_FILE, collect_scans, run_batch, scan_seed
from geomark.errors import InputError
from geomark.export import write_marker_file
from geomark.io import read_markers, read_scan, write_ply
from geomark.markers import MARKER_NAMES
from geomark.synth.procedural import make_body

GOOD = [f"s{i:02d}" for i in range(6)]
#: A PLY whose header declares 10 vertices and one property, with one value.
CORRUPT = b"ply\nformat ascii 1.0\nelement vertex 10\nproperty float x\nend_header\n1\n"


def faulty_estimate(scan, *, method, rng, **runs):
    """estimate_markers, unless a flag file beside the scan stages a fault."""
    path = Path(scan.metadata["path"])
    die = path.with_suffix(".die")
    if die.exists():
        die.unlink()
        os._exit(1)  # the worker process dies, as if killed
    if path.with_suffix(".hang").exists():
        time.sleep(600)
    return estimate_markers(scan, method=method, rng=rng, **runs)


@pytest.fixture(scope="module")
def scans(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scans")
    for i, stem in enumerate(GOOD):
        write_ply(folder / f"{stem}.ply", make_body(20_000, rng=i).points)
    (folder / "corrupt.ply").write_bytes(CORRUPT)
    return folder


@pytest.fixture(scope="module")
def reference(scans, tmp_path_factory):
    """An uninterrupted process-pool run over all the scans."""
    out = tmp_path_factory.mktemp("reference")
    result = run_batch([scans], out, workers=2)
    return out, result


def test_process_pool_writes_one_result_per_scan_errors_and_a_summary(scans, reference):
    out, result = reference
    assert (result.total, result.done, result.skipped, result.failed) == (7, 6, 0, 1)
    assert sorted(p.name for p in out.glob("[!.]*.json")) == [f"{s}.json" for s in GOOD]
    assert not list(out.glob(".*journal*")) and not list(out.glob("*.tmp"))
    with open(out / "errors.csv", newline="") as f:
        errors = list(csv.DictReader(f))
    assert [e["scan"] for e in errors] == ["corrupt"]
    assert "expected" in errors[0]["reason"] and "corrupt.ply" in errors[0]["reason"]
    rows = _summary(out)
    assert [r["scan"] for r in rows] == ["corrupt", *GOOD]  # input order, not finishing order
    assert [r["status"] for r in rows] == ["failed"] + ["done"] * 6
    assert rows[0]["head_z"] == "" and float(rows[1]["seconds"]) > 0
    # each file is the estimate of its scan with the seed derived from its stem
    for stem, row in zip(GOOD[:2], rows[1:3]):
        expected = estimate_markers(read_scan(scans / f"{stem}.ply"), rng=scan_seed(stem))
        written = read_markers(out / f"{stem}.json")
        np.testing.assert_array_equal(written.to_array(), expected.to_array())
        assert written.flags == expected.flags and written.scan == f"{stem}.ply"
        assert float(row["left_knee_z"]) == expected["left_knee"][2]
        assert 1000 < float(row["height"]) < 2200 and 200 < float(row["left_thigh"]) < 700
    assert "seconds" not in json.loads((out / "s00.json").read_text())


def test_the_summary_is_also_parquet_with_the_same_cells(reference):
    from pyarrow import parquet

    out, _ = reference
    table = parquet.read_table(out / "summary.parquet").to_pylist()
    rows = _summary(out)
    assert [r["scan"] for r in table] == [r["scan"] for r in rows]
    for written, row in zip(table, rows):
        assert written["flags_left_wrist"] == row["flags_left_wrist"]
        for column in ("head_z", "left_thigh", "seconds"):
            expected = float(row[column]) if row[column] else None
            assert written[column] == (pytest.approx(expected) if expected is not None else None)


def test_resume_after_an_interrupted_run_gives_the_same_bytes(scans, reference, tmp_path):
    out = tmp_path / "out"
    first = run_batch([scans / f"{s}.ply" for s in GOOD[3:]], out, workers=2)
    assert first.done == 3
    # what a kill leaves: a result cut short, a temporary file never renamed
    (out / "s04.json").write_text('{"scan": "s04.ply", "mark')
    (out / ".s05.json.123.abcd.tmp").write_text("{")
    events = []
    second = run_batch([scans], out, workers=2, resume=True, progress=events.append)
    assert (second.done, second.skipped, second.failed) == (4, 2, 1)
    assert sorted(e["scan"] for e in events if e["status"] == "skipped") == ["s03", "s05"]
    for stem in GOOD:
        name = f"{stem}.json"
        assert (out / name).read_bytes() == (reference[0] / name).read_bytes()
    assert _results(_summary(out)) == _results(_summary(reference[0]))
    with pytest.raises(InputError, match="settings of the first run"):
        run_batch([scans], out, workers=1, resume=True, runs=2)


def test_process_pool_retries_the_scan_of_a_killed_worker_and_cuts_off_a_hung_one(
    scans, reference, tmp_path
):
    folder = tmp_path / "in"
    folder.mkdir()
    for stem in GOOD[:3]:
        shutil.copy(scans / f"{stem}.ply", folder)
    (folder / "s00.die").touch()
    (folder / "s02.hang").touch()
    out = tmp_path / "out"
    result = run_batch([folder], out, workers=2, timeout=4, estimate=faulty_estimate)
    assert not (folder / "s00.die").exists()  # the worker did die once
    assert (result.done, result.failed) == (2, 1)
    for name in ("s00.json", "s01.json"):
        assert (out / name).read_bytes() == (reference[0] / name).read_bytes()
    assert (out / "errors.csv").read_text().splitlines() == [
        "scan,reason",
        "s02,timed out after 4 s",
    ]


def test_dask_local_cluster_gives_the_same_bytes_through_a_killed_worker_and_a_hung_scan(
    scans, reference, tmp_path
):
    folder = tmp_path / "in"
    folder.mkdir()
    for name in ("s01.ply", "s02.ply", "s03.ply", "corrupt.ply"):
        shutil.copy(scans / name, folder)
    (folder / "s01.die").touch()
    (folder / "s03.hang").touch()
    out = tmp_path / "out"
    result = run_batch(
        [folder], out, workers=2, scheduler="local", timeout=6, estimate=faulty_estimate
    )
    with open(out / "errors.csv", newline="") as f:
        errors = {row["scan"]: row["reason"] for row in csv.DictReader(f)}
    assert not (folder / "s01.die").exists()
    assert (result.done, result.failed) == (2, 2), errors
    for name in ("s01.json", "s02.json"):
        assert (out / name).read_bytes() == (reference[0] / name).read_bytes()
    assert set(errors) == {"corrupt", "s03"} and errors["s03"] == "timed out after 6 s"
    reference_rows = {row[0]: row for row in _results(_summary(reference[0]))}
    rows = _results(_summary(out))
    assert rows[:3] == [reference_rows[s] for s in ("corrupt", "s01", "s02")]
    assert rows[3][0] == "s03" and set(rows[3][1:]) == {""}


def test_an_existing_dask_scheduler_is_used_by_its_address(scans, reference, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs=LOOPBACK_HTTP,
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        result = run_batch([scans / "s04.ply", scans / "s05.ply"], tmp_path, scheduler=address)
    assert result.done == 2
    for name in ("s04.json", "s05.json"):
        assert (tmp_path / name).read_bytes() == (reference[0] / name).read_bytes()
    with pytest.raises(InputError, match="expected scheduler 'local' or tcp://HOST:PORT"):
        run_batch([scans / "s04.ply"], tmp_path / "other", scheduler="127.0.0.1:8786")


def test_cli_batch_reads_a_manifest_logs_json_lines_and_reports_failures(scans, tmp_path):
    manifest = tmp_path / "survey.csv"
    manifest.write_text(
        "path,subject,gender,site\n"
        f"{scans / 's00.ply'},1001,female,italy\n"
        f"{scans / 'corrupt.ply'},1002,male,italy\n"
    )
    out = tmp_path / "out"
    proc = run_cli(
        "batch", manifest, "--out", out, "--workers", "1", "--log-json", "--formats", "json,c3d,trc"
    )
    assert proc.returncode == 2
    assert proc.stderr.startswith("geomark: error: expected every scan to be estimated, got 1")
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    assert {(e["scan"], e["status"]) for e in lines[:2]} == {("s00", "done"), ("corrupt", "failed")}
    assert lines[2]["final"]["done"] == 1 and lines[2]["final"]["failed"] == 1
    rows = _summary(out)
    assert [(r["subject"], r["gender"], r["site"]) for r in rows] == [
        ("1001", "female", "italy"), ("1002", "male", "italy"),
    ]  # fmt: skip
    assert json.loads((out / SETTINGS_FILE).read_text()) == {
        "method": "geomark",
        "runs": 1,
        "seed": 0,
        "max_points": 1_000_000,
    }
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "errors.csv", "s00.c3d", "s00.json", "s00.trc", "summary.csv", "summary.parquet",
    ]  # fmt: skip
    again = run_cli("batch", scans / "s00.ply", "--out", out, "--resume", "--quiet", check=True)
    assert again.stdout.startswith("done 0, skipped 1, failed 0 of 1")


def test_c3d_and_trc_files_read_back_with_ezc3d_and_opensim(reference, tmp_path):
    import ezc3d
    import opensim

    markers = read_markers(reference[0] / "s00.json")
    markers.markers["left_wrist"] = np.full(3, np.nan)  # a marker that could not be given
    expected = markers.to_array()
    c3d = ezc3d.c3d(str(write_marker_file(tmp_path / "m.c3d", markers)))
    assert list(c3d["parameters"]["POINT"]["LABELS"]["value"]) == list(MARKER_NAMES)
    assert c3d["parameters"]["POINT"]["UNITS"]["value"] == ["mm"]
    assert c3d["data"]["points"].shape == (4, 13, 1)
    np.testing.assert_allclose(c3d["data"]["points"][:3, :, 0].T, expected, atol=1e-3)  # float32
    table = opensim.TimeSeriesTableVec3(str(write_marker_file(tmp_path / "m.trc", markers)))
    assert list(table.getColumnLabels()) == list(MARKER_NAMES) and table.getNumRows() == 1
    assert table.getTableMetaDataAsString("Units") == "mm"
    flat = table.flatten()  # kept: the matrix below is a view into it
    np.testing.assert_array_equal(flat.getMatrix().to_numpy().reshape(13, 3), expected)
    with pytest.raises(InputError, match="to end in"):
        write_marker_file(tmp_path / "m.mat", markers)


def test_dense_scans_are_thinned_before_the_pipeline(tmp_path):
    body = make_body(400_000, rng=7)
    write_ply(tmp_path / "dense.ply", body.points)
    result = run_batch([tmp_path / "dense.ply"], tmp_path / "out", workers=1, max_points=300_000)
    (row,) = _summary(tmp_path / "out")
    assert result.done == 1 and row["points"] == "400000"
    assert 50_000 < int(row["points_used"]) < 300_000
    errors = np.linalg.norm(
        read_markers(tmp_path / "out" / "dense.json").to_array() - body.truth.to_array(), axis=1
    )
    assert np.nanmean(errors) < 40.0  # still an estimate of this body


def test_inputs_are_files_folders_and_globs_with_distinct_names(scans, tmp_path):
    jobs = collect_scans([scans / "s01.ply", str(scans / "s0[0-2].ply"), scans])
    assert [j.stem for j in jobs] == ["s01", "s00", "s02", "corrupt", "s03", "s04", "s05"]
    (tmp_path / "again").mkdir()
    shutil.copy(scans / "s00.ply", tmp_path / "again")
    with pytest.raises(InputError, match="distinct names"):
        collect_scans([scans, tmp_path / "again"])
    with pytest.raises(InputError, match="no such path"):
        collect_scans([tmp_path / "missing.ply"])
    with pytest.raises(InputError, match="no match"):
        collect_scans([str(tmp_path / "*.ply")])


# --- helpers -------------------------------------------------------------------------


def _summary(out):
    with open(out / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


def _results(rows):
    """The summary rows without what a run measured (empty in the rows of skipped scans)."""
    measured = ("status", "seconds", "points", "points_used")
    return [tuple(v for k, v in row.items() if k not in measured) for row in rows]
