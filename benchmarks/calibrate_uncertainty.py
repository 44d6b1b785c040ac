"""Calibrate the per-marker uncertainty radii on one population, check them on another.

Estimates the markers of every scan of the ``--tune`` population (clean and
degraded, :func:`yardstick.degraded`) and of the ``--report`` population with
each ``--method``; fits :func:`geomark.uncertainty.fit_table` on tune and
writes it (``--out-table``, the table :func:`geomark.uncertainty.with_uncertainty`
reads); then on report measures the coverage - the share of true markers within
their radius - against the nominal level (the calibration curve) and within
k x the 68 % radius, overall and per marker, with and without each evidence
term, as Markdown (``--md``) and a figure (``--figure``,
:func:`geomark.viz.plot_calibration`).

Every estimate is cached as marker JSON under ``--cache`` (keyed by the
population's path, the method and its settings' fingerprint, the variant and
the scan), so a rerun - with more methods, a larger ``--limit`` or after an
interruption - estimates only what is missing. The key does not see a change
of a method's code: delete ``--cache``/*/METHOD-* after one.

Run (nice, one core): ``nice -n 10 .venv/bin/python benchmarks/calibrate_uncertainty.py
--tune /tmp/yard/tune --report /tmp/yard/report --method skeleton --method maier2011
--out-table geomark/data/uncertainty.json --figure docs/figures/uncertainty/calibration.png
--md out/uncertainty.md``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from yardstick import VARIANTS, degraded  # noqa: E402

from geomark import uncertainty  # noqa: E402
from geomark._parallel import map_in_processes  # noqa: E402
from geomark.errors import GeomarkError  # noqa: E402
from geomark.estimate import METHODS  # noqa: E402
from geomark.evaluate import marker_errors  # noqa: E402
from geomark.markers import MARKER_NAMES, MarkerSet  # noqa: E402
from geomark.units import mm_per_unit  # noqa: E402

#: The factors k of the 68 % radius the coverage is read at.
FACTORS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)
#: What is compared: (label, fitted in shares of stature, evidence terms
#: used, widened by the chains' atypicality).
CONFIGS = (
    ("mm, no evidence", False, (), False),
    ("stature", True, (), False),
    ("stature + flags", True, ("flags",), False),
    ("stature + view", True, ("view",), False),
    ("stature + enclosure", True, ("enclosure",), False),
    ("stature + flags + enclosure", True, ("flags", "enclosure"), False),
    ("stature + flags + view + enclosure", True, uncertainty.TERMS, False),
    ("stature + atypicality", True, (), True),
    ("stature + flags + view + enclosure + atypicality", True, uncertainty.TERMS, True),
)
#: The configuration the shipped table is used with, and those the figure draws.
FINAL = CONFIGS[-1][0]
DRAWN = ("stature", "stature + flags + view + enclosure", FINAL)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tune", required=True, help="population the table is fitted on")
    parser.add_argument("--report", required=True, help="population the coverage is read on")
    parser.add_argument("--method", action="append", choices=sorted(METHODS))
    parser.add_argument("--tune-variants", default=",".join(VARIANTS))
    parser.add_argument("--report-variants", default=",".join(VARIANTS))
    parser.add_argument("--limit", type=int, default=0, help="at most this many scans each")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes")
    parser.add_argument("--cache", default="out/uncertainty_cache", help="estimates go here")
    parser.add_argument("--out-table", help="write the fitted table (JSON) here")
    parser.add_argument("--figure", help="write the calibration figure here")
    parser.add_argument("--md", help="write the Markdown report here too")
    args = parser.parse_args(argv)
    methods = args.method or list(METHODS)
    cache = Path(args.cache)
    tune_variants = args.tune_variants.split(",")
    tune = samples(args.tune, methods, tune_variants, args.limit, args.jobs, cache)
    report = samples(
        args.report, methods, args.report_variants.split(","), args.limit, args.jobs, cache
    )
    source = f"{args.tune} ({', '.join(tune_variants)})"
    tables = {
        (by_stature, widen): uncertainty.fit_table(
            {m: [row[:3] for row in rows] for m, rows in tune.items()},
            by_stature=by_stature,
            widen=widen,
            source=source,
        )
        for by_stature, widen in sorted({(config[1], config[3]) for config in CONFIGS})
    }
    if args.out_table:
        # a rerun with fewer methods keeps the others' calibration
        table = tables[True, True]
        if Path(args.out_table).exists():
            old = uncertainty.load_table(args.out_table)
            # an entry written before entries named their terms was fitted
            # with the table's terms: it keeps them
            kept = {
                method: {"terms": old.get("terms", list(uncertainty.TERMS))} | entry
                for method, entry in old["methods"].items()
            }
            table["methods"] = kept | table["methods"]
        Path(args.out_table).write_text(json.dumps(table, indent=1) + "\n")
    text, curves = report_text(tables, tune, report, args)
    print(text)
    if args.md:
        Path(args.md).write_text(text + "\n")
    if args.figure:
        from geomark.viz import plot_calibration

        Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
        plot_calibration(**curves, path=args.figure)


def samples(directory, methods, variants, limit, jobs, cache):
    """{method: [(estimate, truth, evidence, meta), ...]} of a population, estimates cached."""
    plys = sorted(Path(directory).glob("*.ply"))[: limit or None]
    key = hashlib.sha1(str(Path(directory).resolve()).encode()).hexdigest()[:10]
    where = cache / f"{Path(directory).name}-{key}"
    tasks = [
        (str(ply), index, variant, methods, str(where))
        for variant in variants
        for index, ply in enumerate(plys)
    ]
    print(f"{directory}: {len(tasks)} scans x {len(methods)} methods", file=sys.stderr)
    out = {method: [] for method in methods}
    failed = 0
    results = map_in_processes(scan_samples, tasks, jobs, on_done=_progress)
    for (ply, _, variant, *_), result in zip(tasks, results):
        record = json.loads(Path(ply).with_suffix(".json").read_text())
        truth = MarkerSet.from_dict(record["truth"])
        meta = {
            "subject": Path(ply).stem,
            "variant": variant,
            "scanner": record["scanner"].get("scanner", "wb4"),
        }
        for method, (markers, evidence) in result.items():
            if markers is None:
                failed += 1
                continue
            out[method].append((MarkerSet.from_dict(markers), truth, evidence, meta))
    if failed:
        print(f"{directory}: {failed} estimates failed (left out)", file=sys.stderr)
    return out


def scan_samples(ply, index, variant, methods, where):
    """Per method: (marker JSON or None when it failed, the estimate's evidence) of one scan.

    A method's estimate is read from the cache under ``where`` when there,
    else made and written there; the evidence is computed afresh each time
    (so a change of its definition needs no new estimates).
    """
    from geomark.estimate import estimate_markers
    from geomark.experiment import method_fingerprint
    from geomark.io import read_scan
    from geomark.pipeline import preprocess

    record = json.loads(Path(ply).with_suffix(".json").read_text())
    points = degraded(read_scan(ply).points, record, variant, index)
    prepared = None
    out = {}
    for method in methods:
        path = Path(where) / f"{method}-{method_fingerprint(method)}" / variant
        path = path / f"{Path(ply).stem}.json"
        if not path.exists():
            start = time.perf_counter()
            try:
                result = estimate_markers(points, method=method, rng=0).to_dict()
            except GeomarkError as exc:
                result = {"failed": str(exc)}
            result["seconds"] = time.perf_counter() - start
            path.parent.mkdir(parents=True, exist_ok=True)
            temporary = path.with_suffix(".tmp")
            temporary.write_text(json.dumps(result))
            temporary.replace(path)
        data = json.loads(path.read_text())
        if "failed" in data:
            out[method] = (None, None)
            continue
        if prepared is None:
            # the evidence reads the body's points as estimates give them to
            # with_uncertainty: preprocessed (floor, outliers dropped)
            prepared = preprocess(points, rng=0)
        out[method] = (data, uncertainty.marker_evidence(MarkerSet.from_dict(data), prepared))
    return out


def report_text(tables, tune, report, args):
    """Markdown of the coverage on report, and the keywords of :func:`plot_calibration`."""
    from scipy.stats import chi2

    levels = np.array(tables[True, True]["levels"])
    at68 = list(levels).index(uncertainty.LEVEL)
    factors = np.array(FACTORS)
    gaussian = chi2.cdf(factors**2 * chi2.ppf(uncertainty.LEVEL, 3), 3)
    lines = [
        f"Tune: {args.tune} ({args.tune_variants}); report: {args.report} "
        f"({args.report_variants}); limit {args.limit or 'none'}.",
        "",
        "| method | tune estimates | report estimates |",
        "|---|---:|---:|",
    ]
    lines += [f"| {m} | {len(tune[m])} | {len(report[m])} |" for m in report]
    head = [
        "",
        "| method | radii | q = 0.5 | 0.68 | 0.9 | mean abs(observed - q) | median r68 "
        "| unflagged | flagged | enclosed | open | clean | flash scans |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    tune_cv = [
        "",
        "**Tune population, each subject's estimates with radii fitted on the other "
        "subjects (leave one subject out): share of true markers within the radius fitted at "
        "level q, all variants pooled; 68 % radius, mm** (what chose the terms)",
        *head,
    ]
    summary = [
        "",
        "**Report population, radii fitted on all of tune: share of true markers within the "
        "radius fitted at level q (all variants pooled), and the 68 % radius, mm**",
        *head,
    ]
    per_marker = [
        "",
        f"**Report population, {FINAL}: per marker, share within the 68 % radius "
        "(and median radius, mm)**",
        "",
        "| method | " + " | ".join(MARKER_NAMES) + " |",
        "|---|" + "---:|" * len(MARKER_NAMES),
    ]
    by_factor = [
        "",
        f"**Report population, {FINAL}: share within k x the 68 % radius** (3-D Gaussian "
        "errors would give the reference row)",
        "",
        "| method | " + " | ".join(f"k = {k:g}" for k in factors) + " |",
        "|---|" + "---:|" * len(factors),
        "| 3-D Gaussian | " + " | ".join(f"{v:.2f}" for v in gaussian) + " |",
    ]
    curves = {
        "levels": levels, "observed": {}, "faint": {}, "factors": factors, "within": {},
        "by_group": {},
    }  # fmt: skip
    for method in report:
        if not tune[method] or not report[method]:
            lines.append(f"\n{method}: no estimate in one of the populations; left out.")
            continue
        for label, by_stature, terms, widen in CONFIGS:
            radii = cross_validated(method, tune[method], by_stature, terms, widen)
            tune_cv.append(_summary_row(method, label, tune[method], radii, levels))
        rows = report[method]
        errors = np.array([marker_errors(est, truth) for est, truth, _, _ in rows])
        for label, by_stature, terms, widen in CONFIGS:
            radii = radii_array(rows, tables[by_stature, widen], terms)
            summary.append(_summary_row(method, label, rows, radii, levels))
            observed = [uncertainty.coverage(errors, radii[:, j]) for j in range(len(levels))]
            if label in DRAWN:
                curves["observed"][f"{method}: {label}"] = observed
                curves["by_group"][f"{method}: {label}"] = {
                    group: uncertainty.coverage(errors[mask], radii[:, at68][mask])
                    for group, mask in _groups(rows).items()
                }
            if label != FINAL:
                continue
            r68 = radii[:, at68]
            per_marker.append(
                f"| {method} | "
                + " | ".join(
                    f"{uncertainty.coverage(errors[:, i], r68[:, i]):.2f} "
                    f"({np.nanmedian(r68[:, i]):.0f})"
                    for i in range(len(MARKER_NAMES))
                )
                + " |"
            )
            for i, name in enumerate(MARKER_NAMES):
                curves["faint"][f"{method}: {name}"] = [
                    uncertainty.coverage(errors[:, i], radii[:, j, i]) for j in range(len(levels))
                ]
            within = uncertainty.coverage(errors, r68, factors)
            curves["within"][method] = within
            by_factor.append(f"| {method} | " + " | ".join(f"{v:.2f}" for v in within) + " |")
    curves["reference"] = gaussian
    curves["title"] = (
        f"uncertainty calibration on {Path(args.report).name} (fitted on {Path(args.tune).name})"
    )
    return "\n".join(lines + tune_cv + summary + per_marker + by_factor), curves


def radii_array(rows, table, terms):
    """(scans, levels, 13) float : the rows' radii in mm at every level of ``table``."""
    return np.array(
        [[_radii(est, table, q, terms, ev) for q in table["levels"]] for est, _, ev, _ in rows]
    )


def cross_validated(method, rows, by_stature, terms, widen):
    """:func:`radii_array` of ``rows``, each subject's from a table fitted on the others."""
    subjects = np.array([meta["subject"] for *_, meta in rows])
    out = None
    for subject in np.unique(subjects):
        held = subjects == subject
        table = uncertainty.fit_table(
            {method: [row[:3] for row, h in zip(rows, held) if not h]},
            by_stature=by_stature,
            widen=widen,
        )
        radii = radii_array([row for row, h in zip(rows, held) if h], table, terms)
        if out is None:
            out = np.full((len(rows),) + radii.shape[1:], np.nan)
        out[held] = radii
    return out


def _summary_row(method, label, rows, radii, levels):
    """One row of a coverage table: by level, its calibration error and by group at 68 %."""
    errors = np.array([marker_errors(est, truth) for est, truth, _, _ in rows])
    observed = np.array([uncertainty.coverage(errors, radii[:, j]) for j in range(len(levels))])
    at = {q: list(levels).index(q) for q in (0.5, uncertainty.LEVEL, 0.9)}
    r68 = radii[:, at[uncertainty.LEVEL]]
    cells = [f"{uncertainty.coverage(errors[g], r68[g]):.2f}" for g in _groups(rows).values()]
    return (
        f"| {method} | {label} | "
        + " | ".join(f"{observed[j]:.2f}" for j in at.values())
        + f" | {np.nanmean(np.abs(observed - levels)):.3f} | {np.nanmedian(r68):.0f} | "
        + " | ".join(cells)
        + " |"
    )


def _radii(markers, table, level, terms, evidence):
    """(13,) float : the markers' radii in mm (nan where none)."""
    radii = uncertainty.marker_radii(
        markers, table=table, level=level, terms=terms, evidence=evidence
    )
    scale = mm_per_unit(markers.units)
    return np.array([radii.get(name, np.nan) * scale for name in MARKER_NAMES])


def _groups(rows):
    """The (scans, 13) masks the summary's coverage columns are read on."""
    evidence = [[ev[name] for name in MARKER_NAMES] for _, _, ev, _ in rows]
    flagged = np.array([[e["flags"] == "flagged" for e in scan] for scan in evidence])
    enclosed = np.array([[e["enclosure"] == "enclosed" for e in scan] for scan in evidence])
    every = np.ones_like(flagged)
    clean = np.array([meta["variant"] == "clean" for *_, meta in rows])[:, None] & every
    flash = np.array([meta["scanner"] == "flash" for *_, meta in rows])[:, None] & every
    return {
        "unflagged": ~flagged, "flagged": flagged, "enclosed": enclosed, "open": ~enclosed,
        "clean": clean, "flash": flash,
    }  # fmt: skip


def _progress(count, total):
    print(f"\r{count}/{total}", end="\n" if count == total else "", file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
