"""The chapter-4 experiment end to end on a small population with truth."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from geomark.ansur import load_ansur
from geomark.errors import InputError
from geomark.experiment import find_subjects, run_experiment, subject_seed, summarise
from geomark.io import write_ply
from geomark.markers import MARKER_NAMES
from geomark.synth.procedural import make_body


@pytest.fixture(scope="module")
def population(tmp_path_factory):
    """18 procedural subjects (nine men, nine women of ANSUR II) and a corrupt scan."""
    folder = tmp_path_factory.mktemp("population")
    ansur = load_ansur()
    people = np.r_[np.flatnonzero(ansur.male)[:9], np.flatnonzero(~ansur.male)[:9]]
    for i, person in enumerate(people):
        body = make_body(10_000, person=int(person), rng=i)
        write_ply(folder / f"s{i:02d}.ply", body.points)
        meta = {
            "truth": body.truth.to_dict(),
            "gender": "male" if ansur.male[person] else "female",
            "site": "north_america" if i % 2 else "italy",
            "stature": body.stature,
        }
        (folder / f"s{i:02d}.json").write_text(json.dumps(meta))
    (folder / "s99.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 5\n")
    (folder / "s99.json").write_text(json.dumps({"truth": body.truth.to_dict(), "gender": "m"}))
    return folder


@pytest.fixture(scope="module")
def experiment(population, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    subjects = find_subjects(population)
    calls = []
    results = run_experiment(subjects, out, runs=2, progress=lambda d, t: calls.append((d, t)))
    return subjects, results, out, calls


def test_subjects_carry_truth_gender_and_site(population):
    subjects = find_subjects(population)
    assert [s.name for s in subjects] == [f"s{i:02d}" for i in range(18)] + ["s99"]
    assert sum(s.male for s in subjects[:18]) == 9 and subjects[0].site == "italy"
    with pytest.raises(InputError, match="a folder"):
        find_subjects(population / "s00.ply")
    empty = population.parent / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="got none"):
        find_subjects(empty)


def test_every_subject_gets_an_estimate_and_its_monte_carlo(experiment):
    subjects, results, out, calls = experiment
    records = results["maier2011"]
    assert len(records) == 19 and calls[-1] == (19, 19)
    good, bad = records[:18], records[18]
    assert all(r["runs"].shape == (2, 13, 3) for r in good)
    assert len({r["source"] for r in good}) == 1 and good[0]["source"] in ("seeds", "bootstrap")
    assert "error" in bad and "\n" not in bad["error"]
    assert (out / "runs" / "maier2011" / "s99.json").is_file()


def test_the_estimate_is_the_monte_carlos_own(experiment):
    """Seeded from the subject's name, the estimate the Monte Carlo makes is the
    subject's, and the method's own: one estimate fewer per subject, nothing else changed."""
    from geomark.estimate import estimate_markers
    from geomark.io import read_scan
    from geomark.montecarlo import monte_carlo

    subjects, results, _, _ = experiment
    record = results["maier2011"][0]
    scan = read_scan(subjects[0].scan)
    mc = monte_carlo(
        scan, runs=2, rng=subject_seed(subjects[0].name), method="maier2011", progress=False
    )
    np.testing.assert_array_equal(record["markers"], mc.estimate.to_array())
    np.testing.assert_array_equal(record["runs"], mc.runs)
    assert record["flags"] == mc.estimate.flags and record["source"] == mc.source
    assert record["uncertainty"] == mc.estimate.uncertainty and record["uncertainty"]
    own = estimate_markers(scan, method="maier2011", rng=int(mc.seeds[0]))
    np.testing.assert_allclose(record["markers"], own.to_array(), rtol=0, atol=1e-9)


def test_a_rerun_reuses_what_is_done(experiment):
    subjects, results, out, _ = experiment
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "runs" / "maier2011").iterdir()}
    calls = []
    again = run_experiment(subjects, out, runs=2, progress=lambda d, t: calls.append((d, t)))
    assert calls == []
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (out / "runs" / "maier2011").iterdir()}
    np.testing.assert_array_equal(again["maier2011"][0]["runs"], results["maier2011"][0]["runs"])


def test_a_result_of_another_method_by_that_name_is_made_again(experiment):
    subjects, results, out, _ = experiment
    path = out / "runs" / "maier2011" / "s01.json"
    record = json.loads(path.read_text())
    path.write_text(json.dumps(record | {"method_fingerprint": "renamed-since"}))
    calls = []
    again = run_experiment(subjects, out, runs=2, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(1, 1)]  # that subject alone
    assert json.loads(path.read_text())["method_fingerprint"] == record["method_fingerprint"]
    np.testing.assert_array_equal(again["maier2011"][1]["runs"], results["maier2011"][1]["runs"])


def test_the_fingerprint_reads_the_rules_a_preset_name_stands_for(monkeypatch):
    from geomark.experiment import method_fingerprint
    from geomark.label import PRESETS, THESIS_RULES

    before = method_fingerprint("maier2011")
    monkeypatch.setitem(PRESETS, "thesis", THESIS_RULES.replace(knee_height=0.3))
    assert method_fingerprint("maier2011") != before
    monkeypatch.setitem(PRESETS, "thesis", THESIS_RULES)
    assert method_fingerprint("maier2011") == before


def test_summary_tables(experiment):
    subjects, results, _, _ = experiment
    summary = summarise(subjects, results, cv=6)
    entry = summary["methods"]["maier2011"]
    groups = {row["group"] for row in entry["errors"]}
    assert groups == {"all", "italy", "north_america", "male", "female"}
    overall = next(r for r in entry["errors"] if r["group"] == "all" and r["name"] == "all")
    assert overall["n"] == 18 * 13 and 0 < overall["mean"] < 60
    assert entry["failed"] == [("s99", results["maier2011"][18]["error"])]
    assert entry["source"] in (["bootstrap"], ["seeds"])
    assert all(v > 0 for v in entry["spread"].values())
    rows = entry["classification"]["lda"]
    # nine subjects a site are too few for six folds of more than 12: only "all"
    assert {(row["case"], row["site"]) for row in rows} == {
        (case, "all") for case in ("I", "II", "III", "IV", "estimates")
    }
    assert all(0.0 <= row.get("test", row.get("kfold")) <= 1.0 for row in rows)
    assert summary["ansur"]["lda"]["n"] == 6068


def test_a_subject_with_a_marker_not_found_is_left_out_of_the_classification(experiment):
    import copy

    subjects, results, _, _ = experiment
    broken = copy.deepcopy(results)
    record = broken["maier2011"][4]
    hip = MARKER_NAMES.index("left_hip")
    record["markers"] = np.array(record["markers"], dtype=float)
    record["markers"][hip] = np.nan
    record["runs"] = np.array(record["runs"], dtype=float)
    record["runs"][:, hip] = np.nan
    record["flags"] = {**record["flags"], "left_hip": ["not_found"]}
    entry = summarise(subjects, broken, cv=6)["methods"]["maier2011"]
    assert entry["incomplete"] == [["s04", "left_hip"]]
    whole = summarise(subjects, results, cv=6)["methods"]["maier2011"]
    assert whole["incomplete"] == []
    n = {r["case"]: r["n"] for r in entry["classification"]["lda"] if r["site"] == "all"}
    n_whole = {r["case"]: r["n"] for r in whole["classification"]["lda"] if r["site"] == "all"}
    assert n["II"] == n_whole["II"] - 1


def test_subject_seeds_are_stable_across_processes():
    import subprocess
    import sys

    assert subject_seed("s00") == subject_seed("s00") != subject_seed("s01")
    # not Python's hash(), which changes with every process
    code = "from geomark.experiment import subject_seed; print(subject_seed('subject_000'))"
    seeds = {
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True,
            env={"PYTHONHASHSEED": str(k), "PATH": ""},
        ).stdout.strip()
        for k in (1, 2)
    }  # fmt: skip
    assert seeds == {str(subject_seed("subject_000"))}


def test_report_files_hold_the_tables_and_figures(experiment, tmp_path):
    from geomark.experiment import write_report

    subjects, results, _, _ = experiment
    summary = summarise(subjects, results, cv=6)
    paths = write_report(subjects, results, summary, tmp_path)
    markdown = paths["markdown"].read_text()
    assert "thesis Table 9" in markdown and "| all | 234 |" in markdown
    assert "Real-data ceiling" in markdown and "s99" in markdown
    html = paths["html"].read_text()
    assert html.count("<table>") == markdown.count("\n## ") - html.count("<img")
    for src in re.findall(r"src='([^']+)'", html):
        assert (tmp_path / src).stat().st_size > 10_000  # a drawn PNG
    # the Monte-Carlo figures of the subject whose runs spread most and a median one
    spread = [
        np.sqrt(((r["runs"] - r["runs"].mean(axis=0)) ** 2).sum(axis=2).mean(axis=0)).mean()
        for r in results["maier2011"][:18]
    ]
    widest, median = f"s{np.argmax(spread):02d}", f"s{np.argsort(spread)[9]:02d}"
    for name in (widest, median):
        assert f"figures/maier2011_runs_{name}.png" in markdown
        assert f"figures/maier2011_runs_over_{name}.png" in markdown
    assert markdown.count("](figures/maier2011_runs_over_") == 2
    assert f"{widest}, largest spread" in markdown
    with open(paths["csv"], newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 18 * 13 + 1
    errors = [float(r["error_mm"]) for r in rows if r["marker"]]
    # each marker's 68 % radius, in the markers' units, as the estimate gave it
    first = results["maier2011"][0]
    radii = {r["marker"]: float(r["r68"]) for r in rows if r["scan"] == subjects[0].name}
    assert radii == pytest.approx(first["uncertainty"], abs=1e-3)
    mean = next(r for r in summary["methods"]["maier2011"]["errors"] if r["name"] == "all")
    assert np.mean(errors) == pytest.approx(mean["mean"], abs=0.01)
    assert json.loads(paths["json"].read_text())["ansur"]["lda"]["n"] == 6068


def test_normality_shares_per_marker():
    from geomark.experiment import _normality

    rng = np.random.default_rng(4)
    normal = [rng.normal(size=(40, 13, 3)) for _ in range(5)]
    bimodal = [r.copy() for r in normal]
    for runs in bimodal:
        runs[:20, 0] += [12.0, 0.0, 0.0]  # the head's runs fall in two clusters
    shares = _normality(normal)
    assert set(shares) == set(MARKER_NAMES) and shares["head"]["subjects"] == 5
    assert shares["head"]["henze_zirkler"] >= 0.8 and shares["head"]["royston"] >= 0.8
    split = _normality(bimodal)
    assert split["head"]["henze_zirkler"] == 0.0 and split["head"]["royston"] == 0.0
    # too few runs to test anything: nothing is claimed
    assert _normality([r[:3] for r in normal]) == {}


def test_the_experiment_command_resumes_and_writes_the_report(experiment, population, capsys):
    from geomark import cli

    _, _, out, _ = experiment
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "runs" / "maier2011").iterdir()}
    argv = ["experiment", "--scans", str(population), "--out", str(out), "--runs", "2",
            "--classifiers", "lda"]  # fmt: skip
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "report.md" in printed and (out / "report.html").is_file()
    # every subject was done already: nothing was estimated again
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (out / "runs" / "maier2011").iterdir()}
    assert "gender classification, lda" in (out / "report.md").read_text()


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--methods", "nope"], "--methods"),
        (["--classifiers", "forest"], "--classifiers"),
    ],
)
def test_the_experiment_command_refuses_bad_choices(population, tmp_path, capsys, argv, message):
    from geomark import cli

    code = cli.main(["experiment", "--scans", str(population), "--out", str(tmp_path / "r"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and message in err
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_progress_bars_on_stderr_with_and_without_tqdm(capsys, monkeypatch):
    import sys

    from geomark._parallel import progress_callback

    def count_to_three(progress):
        with progress_callback(progress, total=3, unit="subject", desc="exp") as on_done:
            if on_done is not None:
                for done in (1, 2, 3):
                    on_done(done, 3)
        return capsys.readouterr().err

    # stderr is no terminal here: a bar only when asked
    assert count_to_three(None) == "" and count_to_three(False) == ""
    assert "exp: 100%" in count_to_three(True)
    monkeypatch.setitem(sys.modules, "tqdm", None)  # tqdm not installed
    line = count_to_three(True)
    assert line.startswith("\rexp: 1/3 subjects")
    assert "3/3 subjects" in line and "subjects/s, ETA 0 s" in line and line.endswith("\n")
