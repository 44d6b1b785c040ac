"""``geomark evaluate``: marker files from ``geomark estimate`` against truth, end to end."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest
from generic import SAMPLES

from geomark import cli
from geomark.io import read_landmarks
from geomark.markers import MARKER_NAMES
from geomark.truth import truth_markers

STEMS = ("subject_000", "subject_003")


@pytest.fixture(scope="module")
def estimates(tmp_path_factory):
    """Two samples estimated by the command, as a user would, and their truth folders."""
    d = tmp_path_factory.mktemp("evaluate")
    for stem in STEMS:
        out = d / "est" / f"{stem}.json"
        out.parent.mkdir(exist_ok=True)
        assert cli.main(["estimate", str(SAMPLES / f"{stem}.ply"), "--out", str(out)]) == 0
        (d / "lnd").mkdir(exist_ok=True)
        shutil.copy(SAMPLES / f"{stem}.lnd", d / "lnd")
    return d


def _expected_errors(d, stem):
    """mm, computed here from the two files with numpy: the estimate and the .lnd truth."""
    data = json.loads((d / "est" / f"{stem}.json").read_text())
    estimated = np.array([data["markers"][name] for name in MARKER_NAMES])
    truth = truth_markers(read_landmarks(SAMPLES / f"{stem}.lnd")).to_array()
    return np.linalg.norm(estimated - truth, axis=1)  # both mm, both in the scan's frame


def test_a_folder_of_lnd_truth_gives_table_9_per_marker(estimates, capsys):
    d = estimates
    files = [str(d / "est" / f"{stem}.json") for stem in STEMS]
    assert cli.main(["evaluate", *files, "--truth", str(d / "lnd"), "--out", str(d / "t.csv")]) == 0
    printed = capsys.readouterr()
    assert printed.err == "" and printed.out.startswith("2 scans")
    expected = np.array([_expected_errors(d, stem) for stem in STEMS])
    with open(d / "t.csv", newline="") as f:
        rows = {(r["group"], r["name"]): r for r in csv.DictReader(f)}
    # .lnd truth carries no site nor gender: only the "all" group
    assert {group for group, _ in rows} == {"all"}
    for i, name in enumerate(MARKER_NAMES):
        row = rows["all", name]
        assert row["n"] == "2"
        assert float(row["mean"]) == pytest.approx(expected[:, i].mean(), abs=1e-3)
        assert float(row["max"]) == pytest.approx(expected[:, i].max(), abs=1e-3)
        assert float(row["variance"]) == pytest.approx(expected[:, i].var(ddof=1), abs=1e-3)
    overall = rows["all", "all"]
    assert int(overall["n"]) == 26
    assert float(overall["median"]) == pytest.approx(np.median(expected), abs=1e-3)
    line = next(li for li in printed.out.splitlines() if li.startswith("all "))
    assert f"{expected.mean():.1f}" in line.split()


def test_an_index_gives_sites_and_genders(estimates, capsys):
    d = estimates
    index = d / "index.csv"
    index.write_text(
        "scan,gender,site\nlnd/subject_000.ply,female,italy\nlnd/subject_003.ply,m,netherlands\n"
    )
    files = [str(d / "est" / f"{stem}.json") for stem in STEMS]
    for suffix in ("json", "md"):
        out = d / f"t.{suffix}"
        assert cli.main(["evaluate", *files, "--truth", str(index), "--out", str(out)]) == 0
    capsys.readouterr()
    table = json.loads((d / "t.json").read_text())
    assert table["scans"] == list(STEMS)
    groups = {row["group"] for row in table["rows"]}
    assert groups == {"all", "italy", "netherlands", "female", "male"}
    female = next(r for r in table["rows"] if r["group"] == "female" and r["name"] == "all")
    assert female["mean"] == pytest.approx(_expected_errors(d, "subject_000").mean(), abs=1e-6)
    assert female["n"] == 13 and len(female["bias"]) == 3
    assert set(table["flags"]) >= {"gross", "gross_flagged", "far_unflagged", "good"}
    markdown = (d / "t.md").read_text()
    assert "**netherlands: error to truth**" in markdown and "| head | 1 |" in markdown


def _bad_json(d):
    path = d / "subject_000.json"
    path.write_text("{not json")
    return [str(path)]


def _no_truth(d):
    path = d / "nobody.json"
    shutil.copy(d.parent / "est" / "subject_000.json", path)
    data = json.loads(path.read_text())
    path.write_text(json.dumps(data | {"scan": "nobody.ply"}))
    return [str(path)]


def _twice(d):
    path = d.parent / "est" / "subject_000.json"
    return [str(path), str(path)]


@pytest.mark.parametrize(
    ("make", "truth", "out", "message"),
    [
        (_bad_json, "lnd", None, "marker JSON"),
        (_no_truth, "lnd", None, "expected a truth file (nobody.lnd/.json"),
        (_twice, "lnd", None, "one marker file per scan"),
        (_twice, "missing", None, "expected --truth as a folder"),
        (_twice, "lnd", "t.txt", "--out"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(estimates, tmp_path, capsys, make, truth, out, message):
    # the bad inputs sit beside the fixture's folders, as a user's would
    work = estimates / tmp_path.name
    work.mkdir()
    files = make(work)
    argv = ["evaluate", *files, "--truth", str(estimates / truth)]
    if out is not None:
        argv += ["--out", str(tmp_path / "out" / out)]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("geomark: error: ") and err.count("\n") == 1 and message in err
    assert not (tmp_path / "out").exists()
