"""The thesis' chapter 4 as one experiment over any set of scans with truth.

For every subject (a scan with its truth: a :mod:`geomark.synth` subject's
JSON, or CAESAR-style ``.lnd`` landmarks beside the scan) and every method:
a Monte Carlo of ``runs`` runs seeded from the subject's name
(:mod:`geomark.montecarlo`) and, made beside it, the method's estimate of
the scan with the same seed. From those, the analogues of the
thesis' tables: marker errors (Table 9, per site and gender, with bias and
flags), gender classification in the four cases of Tables 10–13 with
several classifiers and the ANSUR II ceiling, Monte-Carlo spread and the
normality of the runs (§4.4).

Every subject's result is written to ``OUT/runs/<method>/<stem>.json`` as
soon as it is done, so a run that is stopped resumes where it was.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np

from ._parallel import map_in_processes, progress_callback
from .errors import GeomarkError, InputError
from .markers import MARKER_NAMES, MarkerSet, to_jsonable
from .units import mm_per_unit

#: Scan suffixes looked for in a folder of subjects.
SCAN_SUFFIXES = (".ply", ".pcd", ".xyz", ".npy")


@dataclasses.dataclass(frozen=True)
class Subject:
    """One scan with its truth.

    Attributes
    ----------
    scan : Path
    truth : MarkerSet
    male : bool or None
    site : str or None
    stature : float or None
        Truth stature in the truth's units (a synth subject's), else None:
        the truth's height feature then takes the estimate's stature.
    """

    scan: Path
    truth: MarkerSet
    male: bool | None = None
    site: str | None = None
    stature: float | None = None

    @property
    def name(self):
        """str : the scan's stem, which names its results."""
        return self.scan.stem


def find_subjects(folder, *, index=None):
    """The subjects of a folder: each scan with its truth beside it.

    Parameters
    ----------
    folder : str or Path
        Scans (``.ply``, ``.pcd``, ``.xyz``, ``.npy``) each with a truth file
        of the same stem: a geomark.synth subject JSON (truth, gender, site,
        stature) or a CAESAR ``.lnd``.
    index : str or Path, optional
        A CSV with columns ``scan`` (stem or file name), ``gender``
        (``male``/``female``, or ``m``/``f``) and optionally ``site``, for
        subjects whose truth carries neither.

    Returns
    -------
    list of Subject
        Sorted by scan name. Scans without truth are left out.

    Raises
    ------
    InputError
        No folder, or no scan with truth in it.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"expected a folder of scans with truth, got {folder}")
    extra = read_index(index) if index is not None else {}
    subjects = []
    for scan in sorted(p for p in folder.iterdir() if p.suffix.lower() in SCAN_SUFFIXES):
        found = subject_truth(scan.with_suffix(""), extra.get(scan.stem, {}))
        if found is not None:
            subjects.append(Subject(scan, *found))
    if not subjects:
        raise InputError(
            f"expected scans with a truth file of the same stem (.json or .lnd) in {folder}, "
            "got none"
        )
    return subjects


def subject_truth(base, info=None):
    """The truth of one subject from the file beside its scan, or None when there is none.

    Parameters
    ----------
    base : str or Path
        The scan's path without its suffix: ``base.json`` (a geomark.synth
        subject: truth, gender, site, stature) is read, else ``base.lnd``
        (CAESAR landmarks: truth only).
    info : dict, optional
        ``male`` and ``site`` from an index (:func:`find_subjects`), which
        win over the subject file's.

    Returns
    -------
    (MarkerSet, bool or None, str or None, float or None) or None
        Truth, male, site and truth stature (see :class:`Subject`).
    """
    from .io import read_json, read_landmarks
    from .truth import truth_markers

    base, info = Path(base), info or {}
    synth, landmarks = base.with_name(base.name + ".json"), base.with_name(base.name + ".lnd")
    if synth.is_file() and isinstance(data := read_json(synth), dict) and "truth" in data:
        truth = MarkerSet.from_dict(data["truth"])
        male = info.get("male", _male(data.get("gender")))
        return truth, male, info.get("site", data.get("site")), data.get("stature")
    if landmarks.is_file():
        truth = truth_markers(read_landmarks(landmarks), scan=base.name)
        return truth, info.get("male"), info.get("site"), None
    return None


def run_experiment(subjects, out_dir, *, methods=("maier2011",), runs=10, n_jobs=1, progress=None):
    """Estimate every subject with every method, with a Monte Carlo of ``runs``.

    Parameters
    ----------
    subjects : list of Subject
    out_dir : str or Path
        Results go to ``out_dir/runs/<method>/<stem>.json``; a subject whose
        result is there already is not run again.
    methods : sequence of str
    runs : int
        Monte-Carlo runs per subject (thesis: 10), at least 2.
    n_jobs : int
        Worker processes; subjects are spread over them.
    progress : bool, callable or None
        ``True``: a bar on stderr with rate and ETA (tqdm's; a counter line
        without tqdm); a callable: called with (done, total) after every
        subject and method; ``None`` (default): a bar when stderr is a
        terminal; ``False``: nothing.

    Returns
    -------
    dict of str to list of dict
        Per method, one record per subject: ``name``, ``markers`` (13, 3),
        ``flags``, ``frame``, ``units``, ``runs`` (r, 13, 3), ``source``, or
        ``error`` (one line) when the scan was refused.
    """
    from .estimate import METHODS

    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InputError(f"expected methods from {sorted(METHODS)}, got {unknown}")
    out_dir = Path(out_dir)
    jobs = []
    for method in methods:
        (out_dir / "runs" / method).mkdir(parents=True, exist_ok=True)
        for subject in subjects:
            path = out_dir / "runs" / method / f"{subject.name}.json"
            if not _valid_result(path, runs, method_fingerprint(method)):
                jobs.append((str(subject.scan), method, int(runs), str(path)))
    with progress_callback(progress, total=len(jobs), unit="subject", desc="experiment") as on_done:
        map_in_processes(_one, [(job,) for job in jobs], n_jobs, on_done=on_done)
    return {
        method: [_load(out_dir / "runs" / method / f"{subject.name}.json") for subject in subjects]
        for method in methods
    }


def summarise(subjects, results, *, cv=10, classifiers=("lda",), rng=0):
    """The experiment's tables from :func:`run_experiment`'s results.

    Returns
    -------
    dict
        Per method: ``errors`` (:func:`geomark.evaluate.error_table` rows
        per site and gender), ``flags`` (:func:`geomark.evaluate.flag_summary`),
        ``spread`` (per marker, mm: the median over subjects of the
        Monte-Carlo RMS spread), ``source`` (how the Monte Carlo differed),
        ``classification`` (per classifier, :func:`geomark.classify.thesis_cases`
        rows), ``failed`` (names and reasons) and ``incomplete`` (subjects left
        out of the classification for a marker not found, and which); and
        ``ansur`` (the ANSUR II ceiling of each classifier).
    """
    from .classify import ansur_ceiling, thesis_cases
    from .evaluate import evaluate_markers
    from .features import segment_features

    summary = {"methods": {}, "ansur": {c: ansur_ceiling(classifier=c, cv=cv) for c in classifiers}}
    for method, records in results.items():
        ok = [(s, r) for s, r in zip(subjects, records) if "error" not in r]
        failed = [(s.name, r["error"]) for s, r in zip(subjects, records) if "error" in r]
        if not ok:
            summary["methods"][method] = {"failed": failed}
            continue
        estimates = [_marker_set(r, r["markers"], method) for _, r in ok]
        means = [_marker_set(r, np.mean(r["runs"], axis=0), method) for _, r in ok]
        truths = [s.truth for s, _ in ok]
        groups = [f"{s.site or 'unknown'}" for s, _ in ok]
        genders = [
            "male" if s.male else "female" if s.male is not None else "unknown" for s, _ in ok
        ]
        table = evaluate_markers(estimates, truths, sites=groups, genders=genders)
        spread = np.median(
            [_monte_carlo(r).spread * mm_per_unit(r["units"]) for _, r in ok], axis=0
        )
        entry = {
            "normality": _normality([r["runs"] for _, r in ok]),
            "errors": table["rows"],
            "error_matrix": table["errors"],
            "flags": table["flags"],
            "spread": dict(zip(MARKER_NAMES, spread.tolist())),
            "source": sorted({r["source"] for _, r in ok}),
            "failed": failed,
        }
        male = np.array([s.male for s, _ in ok])
        if all(s.male is not None for s, _ in ok) and 0 < male.sum() < len(male):
            truth_statures = [
                s.stature if s.stature is not None else e.frame["stature"]
                for (s, _), e in zip(ok, estimates)
            ]
            features = {
                "truth": segment_features(truths, statures=truth_statures),
                "estimates": segment_features(estimates),
                "means": segment_features(means),
            }
            # a subject with a marker not found has no segment length there:
            # classify the complete ones and say which were left out
            complete = np.all([np.isfinite(f).all(axis=1) for f in features.values()], axis=0)
            entry["incomplete"] = [
                [
                    s.name,
                    ", ".join(n for n in MARKER_NAMES if "not_found" in e.flags.get(n, ()))
                    or "a Monte-Carlo run's",
                ]
                for (s, _), e, keep in zip(ok, estimates, complete)
                if not keep
            ]
            features = {k: f[complete] for k, f in features.items()}
            male = male[complete]
            groups = list(np.array(groups)[complete])
            sites = np.array(groups) if len(set(groups)) > 1 else None
            folds = int(min(cv, male.sum(), (~male).sum()))
            entry["classification"] = {
                c: thesis_cases(
                    features["truth"],
                    features["estimates"],
                    male.astype(bool),
                    means=features["means"],
                    sites=sites,
                    classifier=c,
                    cv=folds,
                    rng=rng,
                )  # fmt: skip
                for c in classifiers
            }
        summary["methods"][method] = entry
    return summary


def _normality(all_runs):
    """Per marker: the share of subjects whose Monte-Carlo runs pass each normality test."""
    from .stats import normality_tests

    passed = {name: {} for name in MARKER_NAMES}
    tested = dict.fromkeys(MARKER_NAMES, 0)
    for runs in all_runs:
        if len(runs) < 4:
            continue  # Royston's test needs four runs, the others a covariance
        for m, name in enumerate(MARKER_NAMES):
            try:
                tests = normality_tests(runs[:, m])
            except InputError:
                continue  # runs that do not spread in 3-D
            tested[name] += 1
            for test in tests.values():
                passed[name][test.name] = passed[name].get(test.name, 0) + int(test.normal)
    return {
        name: {"subjects": tested[name]}
        | {test: count / tested[name] for test, count in passed[name].items()}
        for name in MARKER_NAMES
        if tested[name]
    }


def subject_seed(name):
    """A seed from a subject's name: the same for every order, worker and run.

    >>> subject_seed("subject_000") == subject_seed("subject_000")
    True
    """
    return int.from_bytes(hashlib.sha256(name.encode("utf-8")).digest()[:4], "little")


def _one(job):
    """One subject with one method: its estimate and Monte Carlo; the result written.

    The estimate is the one the Monte Carlo makes (seeded from the subject's
    name: run 0, or the mean of the first runs for a method that averages
    them), so nothing is estimated twice.
    """
    from .io import _write_atomic, read_scan
    from .montecarlo import monte_carlo

    scan_path, method, runs, out = job
    name = Path(scan_path).stem
    try:
        scan = read_scan(scan_path)
        mc = monte_carlo(scan, runs=runs, rng=subject_seed(name), method=method, progress=False)
        markers = mc.estimate
        record = {
            "name": name,
            "markers": markers.to_array().tolist(),
            "flags": markers.flags,
            "uncertainty": markers.uncertainty,
            "frame": markers.to_dict()["frame"],
            "units": markers.units,
            "runs": mc.runs.tolist(),
            "source": mc.source,
            "method_fingerprint": method_fingerprint(method),
        }
    except GeomarkError as exc:
        record = {
            "name": name,
            "error": " ".join(str(exc).split()),
            "method_fingerprint": method_fingerprint(method),
        }
    _write_atomic(Path(out), lambda f: f.write(json.dumps(record).encode("utf-8")), what="result")


def _valid_result(path, runs, fingerprint):
    if not path.is_file():
        return False
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if record.get("method_fingerprint") != fingerprint:
        return False  # made by another method of that name (renamed, or its preset changed)
    return "error" in record or len(record.get("runs", ())) == runs


def method_fingerprint(method):
    """A short hash of what a method's estimator is set to: a stored result made
    under the same name by other settings is not reused.

    >>> method_fingerprint("maier2011") == method_fingerprint("maier2011")
    True
    """
    from .estimate import METHODS
    from .label import as_rules

    entry = METHODS[method]
    preset = entry.estimator(**entry.params).get_params(deep=False)
    if "rules" in preset:
        # a preset's name stands for its rules: a change of them is a change
        preset["rules"] = as_rules(preset["rules"])
    text = f"{entry.estimator.__qualname__}{sorted(preset.items(), key=lambda kv: kv[0])!r}"
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def _load(path):
    record = json.loads(path.read_text(encoding="utf-8"))
    if "error" not in record:
        record["markers"] = np.asarray(record["markers"], dtype=np.float64)
        record["runs"] = np.asarray(record["runs"], dtype=np.float64)
    return record


def _marker_set(record, markers, method):
    # records written before the radii were kept have none
    return MarkerSet.from_array(
        markers, flags=record["flags"], units=record["units"], method=method,
        scan=record["name"], frame=record["frame"],
        uncertainty=record.get("uncertainty") or {},
    )  # fmt: skip


def _male(gender):
    if gender is None:
        return None
    text = str(gender).strip().lower()
    if text in ("male", "m", "man"):
        return True
    if text in ("female", "f", "woman"):
        return False
    raise InputError(f"expected gender male or female, got {gender!r}")


def read_index(path):
    """An index CSV of subjects (see :func:`find_subjects`) by scan stem.

    Returns
    -------
    dict of str to dict
        Per stem: ``male``, ``site`` when given, and ``base``: the row's scan
        path without its suffix, relative to the index's folder (where its
        truth file is looked for by :func:`subject_truth`).
    """
    path = Path(path)
    try:
        with open(path, encoding="utf-8", newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"expected a readable index CSV, got {exc}: {path}") from None
    if not rows or not {"scan", "gender"} <= set(rows[0]):
        raise InputError(f"expected index columns scan, gender[, site] in {path}")
    return {
        Path(row["scan"]).stem: {
            "male": _male(row["gender"]),
            "base": (path.parent / row["scan"]).with_suffix(""),
        }
        | ({"site": row["site"]} if row.get("site") else {})
        for row in rows
    }


def write_report(subjects, results, summary, out_dir):
    """Write the experiment's report and raw results into ``out_dir``.

    ``report.md`` and ``report.html`` (the same tables, the figures as PNG
    under ``figures/``) hold the analogues of thesis Tables 9–13 with the
    thesis' numbers beside ours; ``results.csv`` has one row per method,
    scan and marker (position, error, flags); ``summary.json`` the summary.

    Returns
    -------
    dict of str to Path
    """
    from . import viz
    from .classify import THESIS_ACCURACY
    from .evaluate import THESIS_TABLE9_ROWS, marker_errors

    out_dir = Path(out_dir)
    (out_dir / "figures").mkdir(parents=True, exist_ok=True)
    sections, figures = [], []
    for method, entry in summary["methods"].items():
        records = results[method]
        if "errors" not in entry:
            sections.append((f"{method}: every scan failed", ["scan", "reason"], entry["failed"]))
            continue
        rows = [r for r in entry["errors"] if r["group"] == "all"]
        sections.append(
            (
                f"{method}: marker error to truth (thesis Table 9 beside it)",
                ["marker", "n", "mean", "min", "max", "median", "variance", "coronal mean",
                 "bias left/back/up", "thesis mean", "thesis median", "thesis variance"],
                [
                    [r["name"], r["n"], *(f"{r[k]:.1f}" for k in ("mean", "min", "max", "median")),
                     f"{r['variance']:.0f}", f"{r['coronal_mean']:.1f}",
                     " / ".join(f"{v:+.1f}" for v in r["bias"]),
                     *(f"{THESIS_TABLE9_ROWS[r['name']][i]:g}" for i in (0, 3, 4))]
                    for r in rows
                ],
            )
        )  # fmt: skip
        overall = [r for r in entry["errors"] if r["name"] == "all" and r["group"] != "all"]
        sections.append(
            (
                f"{method}: mean error per site and gender",
                ["group", "markers", "mean (mm)", "median (mm)"],
                [[r["group"], r["n"], f"{r['mean']:.1f}", f"{r['median']:.1f}"] for r in overall],
            )
        )
        flags = entry["flags"]
        sections.append(
            (
                f"{method}: do flags catch the gross errors?",
                ["markers > 50 mm off", "flagged", "> 100 mm off", "of them unflagged",
                 "markers < 25 mm off", "flagged"],
                [[flags["gross"], _percent(flags["gross_flagged"]), flags["far"],
                  flags["far_unflagged"], flags["good"], _percent(flags["good_flagged"])]],
            )
        )  # fmt: skip
        sections.append(
            (
                f"{method}: Monte-Carlo spread (median over subjects of the RMS distance of "
                f"the runs to their mean; the runs differ by {', '.join(entry['source'])})",
                ["marker", "spread (mm)"],
                [[name, f"{value:.2f}"] for name, value in entry["spread"].items()],
            )
        )
        if entry["normality"]:
            tests = ("mardia_skewness", "mardia_kurtosis", "royston", "henze_zirkler")
            sections.append(
                (
                    f"{method}: share of subjects whose Monte-Carlo runs are normal at 5 % "
                    "(thesis §4.4)",
                    ["marker", "subjects", *tests],
                    [
                        [name, result["subjects"], *(_percent(result.get(t)) for t in tests)]
                        for name, result in entry["normality"].items()
                    ],
                )
            )
        for classifier, cases in entry.get("classification", {}).items():
            sections.append(
                (
                    f"{method}: gender classification, {classifier} (thesis Tables 10–13 "
                    "beside it; 'estimates' = trained and tested on estimates alone)",
                    ["case", "site", "n", "resubstitution", "k-fold", "test", "thesis"],
                    [
                        [c["case"], c["site"], c["n"], _percent(c.get("resubstitution")),
                         _percent(c.get("kfold")), _percent(c.get("test")),
                         _thesis_accuracy(THESIS_ACCURACY, c)]
                        for c in cases
                    ],
                )
            )  # fmt: skip
        if entry["failed"]:
            sections.append((f"{method}: scans refused", ["scan", "reason"], entry["failed"]))
        if entry.get("incomplete"):
            sections.append(
                (
                    f"{method}: left out of the classification (a marker not found)",
                    ["scan", "markers not found"],
                    entry["incomplete"],
                )
            )
        path = out_dir / "figures" / f"{method}_errors.png"
        viz.plot_error_histograms(entry["error_matrix"], title=f"{method}: error", path=path)
        figures.append((f"{method}: error histograms", path))
        to_mean, to_truth = _mahalanobis(subjects, records)
        if np.isfinite(to_mean).any():
            for label, distances in (("to the runs' mean", to_mean), ("to truth", to_truth)):
                path = out_dir / "figures" / f"{method}_mahalanobis_{label.split()[-1]}.png"
                viz.plot_mahalanobis(distances, title=f"{method}: Mahalanobis {label}", path=path)
                figures.append((f"{method}: Mahalanobis distances {label}", path))
        for label, (subject, record) in _example_subjects(subjects, records).items():
            figures += _run_figures(method, label, subject, record, out_dir / "figures")
    sections.append(
        (
            "Real-data ceiling: the 12 features measured on ANSUR II",
            ["classifier", "n", "resubstitution", "k-fold"],
            [[c, r["n"], _percent(r["resubstitution"]), _percent(r["kfold"])]
             for c, r in summary["ansur"].items()],
        )
    )  # fmt: skip
    paths = {
        "markdown": out_dir / "report.md",
        "html": out_dir / "report.html",
        "csv": out_dir / "results.csv",
        "json": out_dir / "summary.json",
    }
    paths["markdown"].write_text(_markdown(sections, figures, out_dir), encoding="utf-8")
    paths["html"].write_text(_html(sections, figures, out_dir), encoding="utf-8")
    with open(paths["csv"], "w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["method", "scan", "marker", "x", "y", "z", "units", "error_mm", "r68", "flags"]
        )
        for method, records in results.items():
            for subject, record in zip(subjects, records):
                if "error" in record:
                    writer.writerow(
                        [method, subject.name, "", "", "", "", "", "", "", record["error"]]
                    )
                    continue
                estimate = _marker_set(record, record["markers"], method)
                errors = marker_errors(estimate, subject.truth)
                radii = estimate.uncertainty
                for name, xyz, error in zip(MARKER_NAMES, record["markers"], errors):
                    radius = f"{radii[name]:.3f}" if name in radii else ""
                    writer.writerow(
                        [method, subject.name, name, *(f"{v:.3f}" for v in xyz),
                         record["units"], f"{error:.2f}", radius, ";".join(record["flags"][name])]
                    )  # fmt: skip
    paths["json"].write_text(json.dumps(to_jsonable(summary), indent=1), encoding="utf-8")
    return paths


def _mahalanobis(subjects, records):
    """(runs, 13) Mahalanobis distances of every run to its mean and to truth, pooled."""
    pairs = [
        (mc.mahalanobis_to_mean(), mc.mahalanobis_to(subject.truth))
        for subject, record in zip(subjects, records)
        if "error" not in record and len(record["runs"]) >= 4
        for mc in [_monte_carlo(record)]
    ]
    if not pairs:
        empty = np.full((0, len(MARKER_NAMES)), np.nan)
        return empty, empty
    return tuple(np.concatenate(side) for side in zip(*pairs))


def _example_subjects(subjects, records):
    """The subjects whose Monte-Carlo runs spread most and a median one, by label."""
    done = [(s, r) for s, r in zip(subjects, records) if "error" not in r]
    if not done:
        return {}
    spread = [_monte_carlo(r).spread.mean() * mm_per_unit(r["units"]) for _, r in done]
    order = np.argsort(spread, kind="stable")
    picked = {"largest spread": done[order[-1]], "median spread": done[order[len(order) // 2]]}
    if picked["largest spread"][0] is picked["median spread"][0]:
        del picked["median spread"]
    return picked


def _run_figures(method, label, subject, record, folder):
    """Figures of one subject's Monte-Carlo runs (thesis Figs. 45–48): (title, path) pairs."""
    from . import viz
    from .io import read_scan

    mc = _monte_carlo(record)
    mean = float(mc.spread.mean() * mm_per_unit(mc.units))
    common = dict(truth=subject.truth, frame=record["frame"], units=record["units"])
    title = f"{method}, {subject.name} ({label}: mean spread {mean:.1f} mm), {len(mc.runs)} runs"
    histograms = folder / f"{method}_runs_{subject.name}.png"
    viz.plot_run_histograms(mc.runs, title=title, path=histograms, **common)
    over = folder / f"{method}_runs_over_{subject.name}.png"
    points = read_scan(subject.scan).points
    viz.plot_runs_over_projection(points, mc.runs, title=title, path=over, **common)
    return [
        (f"{method}: Monte-Carlo runs of {subject.name}, {label} (thesis Figs. 45–47)", histograms),
        (f"{method}: the runs of {subject.name} over the scan (thesis Fig. 48)", over),
    ]


def _monte_carlo(record):
    """The MonteCarlo of a stored result."""
    from .montecarlo import MonteCarlo

    return MonteCarlo(record["runs"], record["units"], record["source"], np.array([]))


def _percent(value):
    return "" if value is None or not np.isfinite(value) else f"{100 * value:.1f} %"


def _thesis_accuracy(table, row):
    if row["site"] != "all" or row["case"] not in table:
        return ""
    value = table[row["case"]].get("test", table[row["case"]].get("kfold"))
    return _percent(value)


def _markdown(sections, figures, out_dir):
    lines = ["# geomark experiment", ""]
    for title, header, rows in sections:
        lines += [f"## {title}", "", "| " + " | ".join(header) + " |"]
        lines += ["|" + "---|" * len(header)]
        lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
        lines.append("")
    for title, path in figures:
        lines += [f"## {title}", "", f"![{title}]({path.relative_to(out_dir)})", ""]
    return "\n".join(lines)


def _html(sections, figures, out_dir):
    from html import escape

    parts = ["<!doctype html><meta charset='utf-8'><title>geomark experiment</title>",
             "<style>body{font-family:sans-serif;max-width:80em;margin:auto}"
             "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}"
             "</style><h1>geomark experiment</h1>"]  # fmt: skip
    for title, header, rows in sections:
        parts.append(f"<h2>{escape(title)}</h2><table><tr>")
        parts += [f"<th>{escape(str(h))}</th>" for h in header]
        parts.append("</tr>")
        for row in rows:
            parts.append("<tr>" + "".join(f"<td>{escape(str(v))}</td>" for v in row) + "</tr>")
        parts.append("</table>")
    for title, path in figures:
        src = escape(str(path.relative_to(out_dir)))
        parts.append(f"<h2>{escape(title)}</h2><img src='{src}' alt='{escape(title)}'>")
    return "\n".join(parts) + "\n"
