"""The synthetic yardstick: methods × populations × degradations.

For every population directory (made by ``geomark synth --population NAME``)
and every method of :data:`geomark.estimate.METHODS`, estimate the markers of
each scan, clean and degraded (:func:`geomark.synth.yardstick.degrade_scan`,
seeded per scan: 3 mm noise, 1 % outliers, the middle of the left forearm
removed), and write Markdown: a summary row per population × method × variant
(mean / median / max error over all markers, failures, median seconds per
scan), per-marker means of the clean scans, the clean error split by the pose
and scanner conditions real scans fail on, and the girth match against ANSUR II.

Run (nice, one core): ``nice -n 10 .venv/bin/python benchmarks/yardstick.py
--data caesar=DIR1 --data tune=DIR2 --data report=DIR3 [--method skeleton]
[--variants clean,noise,outliers,forearm] [--jobs 1] --out FILE.md``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from geomark.errors import GeomarkError
from geomark.estimate import METHODS, estimate_markers
from geomark.evaluate import error_table
from geomark.markers import MARKER_NAMES, MarkerSet
from geomark.synth.yardstick import degrade_scan

#: Degradations: name -> keywords of degrade_scan (``remove`` is filled per scan).
VARIANTS = {
    "clean": {},
    "noise": {"noise": 3.0},
    "outliers": {"outliers": 0.01},
    "forearm": {"remove": "left"},
}

#: Conditions of a subject (from its JSON) that real scans fail on.
CONDITIONS = {
    "hands touch thighs": lambda r: min(r.get("yardstick", {}).get("hand_thigh_gap", [99])) <= 5,
    "elbow flexed 15-70 deg": lambda r: max(r["pose"]["elbow_flexion"]) >= 15,
    "shoulders raised > 5 deg": lambda r: max(r["pose"].get("shoulder_elevation", [0])) > 5,
    "head tilted > 10 deg": lambda r: abs(r["pose"].get("head_tilt", 0)) > 10,
    "feet < 150 mm apart": lambda r: r["pose"]["feet_apart"] < 150,
    "flash single view": lambda r: r["scanner"].get("scanner", "wb4") == "flash",
}


def load_population(directory, limit=0):
    """(stem, points, truth MarkerSet, record) for the subjects of a directory."""
    from geomark.io import read_scan

    out = []
    for ply in sorted(Path(directory).glob("*.ply"))[: limit or None]:
        record = json.loads(ply.with_suffix(".json").read_text())
        out.append((ply.stem, read_scan(ply).points, MarkerSet.from_dict(record["truth"]), record))
    return out


def degraded(points, record, variant, index):
    """The scan points of one variant, seeded by the subject's index."""
    options = dict(VARIANTS[variant])
    if not options:
        return points
    if options.get("remove"):
        joints = record["rig_joints"]
        options["remove"] = (joints["left_elbow"], joints["left_wrist"])
    rng = np.random.default_rng([index, list(VARIANTS).index(variant)])
    return degrade_scan(points, rng, **options)


def run(population, method, variant):
    """Estimated markers, truths, records, seconds and failures of one cell."""
    est, truths, records, seconds, failed = [], [], [], [], []
    for i, (stem, points, truth, record) in enumerate(population):
        scan = degraded(points, record, variant, i)
        start = time.perf_counter()
        try:
            markers = estimate_markers(scan, method=method, rng=0)
        except GeomarkError as exc:
            failed.append(f"{stem}: {exc}")
            continue
        seconds.append(time.perf_counter() - start)
        est.append(markers)
        truths.append(truth)
        records.append(record)
    return est, truths, records, seconds, failed


def gross_errors(estimates, errors, limit=100.0):
    """How many markers are more than ``limit`` mm off, and how many of
    those carry no flag (the errors a user would not be warned of)."""
    off = np.nan_to_num(errors, nan=0.0) > limit
    silent = [
        not ms.flags.get(name)
        for ms, row in zip(estimates, off)
        for name, bad in zip(MARKER_NAMES, row)
        if bad
    ]
    return int(off.sum()), int(sum(silent))


def girth_rows(name, records):
    """Girth/stature quantiles of a population against ANSUR II's, by gender."""
    from geomark.ansur import load_ansur

    ansur = load_ansur()
    rows = []
    for girth in ("waistcircumference", "buttockcircumference", "chestcircumference"):
        for gender, male in (("men", True), ("women", False)):
            ours = [
                r["yardstick"]["girths"][girth] / r["stature"]
                for r in records
                if "girths" in r.get("yardstick", {}) and (r["gender"] == "male") == male
            ]
            if len(ours) < 2:
                continue
            real = (
                ansur.columns[girth][ansur.male == male]
                / ansur.columns["stature"][ansur.male == male]
            )
            q = (0.1, 0.5, 0.9)
            a, b = np.quantile(ours, q), np.quantile(real, q)
            rows.append(
                f"| {name} | {girth} / stature | {gender} | {len(ours)} | "
                + " / ".join(f"{v:.3f}" for v in a)
                + " | "
                + " / ".join(f"{v:.3f}" for v in b)
                + " |"
            )
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", action="append", required=True, metavar="NAME=DIR")
    parser.add_argument("--method", action="append", choices=sorted(METHODS))
    parser.add_argument("--variants", default=",".join(VARIANTS))
    parser.add_argument("--limit", type=int, default=0, help="at most this many scans each")
    parser.add_argument("--out", help="write the Markdown here too")
    args = parser.parse_args(argv)
    methods = args.method or list(METHODS)
    variants = args.variants.split(",")
    summary = [
        "| population | method | variant | scans | failed | mean | median | max "
        "| > 100 mm (unflagged) | s/scan |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    per_marker = [
        "| population | method | " + " | ".join(MARKER_NAMES) + " |",
        "|---|---|" + "---:|" * len(MARKER_NAMES),
    ]
    conditions = [
        "| population | method | condition | scans | mean | median | others | others' mean |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    girths = [
        "| population | measure | gender | n | synthetic 10/50/90 % | ANSUR II 10/50/90 % |",
        "|---|---|---|---:|---|---|",
    ]
    for spec in args.data:
        name, directory = spec.split("=", 1)
        population = load_population(directory, args.limit)
        girths += girth_rows(name, [p[3] for p in population])
        for method in methods:
            for variant in variants:
                est, truths, records, seconds, failed = run(population, method, variant)
                if not est:
                    summary.append(
                        f"| {name} | {method} | {variant} | 0 | {len(failed)} | | | | | |"
                    )
                    continue
                table = error_table(est, truths)
                errors = table["errors"]
                gross, unflagged = gross_errors(est, errors)
                summary.append(
                    f"| {name} | {method} | {variant} | {len(est)} | {len(failed)} "
                    f"| {np.nanmean(errors):.1f} | {np.nanmedian(errors):.1f} "
                    f"| {np.nanmax(errors):.0f} | {gross} ({unflagged}) "
                    f"| {np.median(seconds):.2f} |"
                )
                print(summary[-1], flush=True)
                if variant != "clean":
                    continue
                per_marker.append(
                    f"| {name} | {method} | "
                    + " | ".join(f"{v:.0f}" for v in np.nanmean(errors, axis=0))
                    + " |"
                )
                scan_mean = np.nanmean(errors, axis=1)
                for label, test in CONDITIONS.items():
                    hit = np.array([test(r) for r in records])
                    if hit.any():
                        rest = f"{scan_mean[~hit].mean():.1f}" if (~hit).any() else ""
                        conditions.append(
                            f"| {name} | {method} | {label} | {hit.sum()} "
                            f"| {scan_mean[hit].mean():.1f} | {np.median(scan_mean[hit]):.1f} "
                            f"| {(~hit).sum()} | {rest} |"
                        )
    text = "\n".join(
        [
            "**Error over all 13 markers, mm**",
            "",
            *summary,
            "",
            "**Clean scans: mean error per marker, mm**",
            "",
            *per_marker,
            "",
            "**Clean scans: mean per-scan error by condition, mm**",
            "",
            *conditions,
            "",
            "**Girths against ANSUR II (girth / stature)**",
            "",
            *girths,
        ]
    )
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
