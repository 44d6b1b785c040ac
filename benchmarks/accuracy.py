"""Accuracy of maier2011 markers on a directory of scans with truth.

For every ``*.ply`` in ``--data`` with truth beside it, estimate the markers
and compare them to the truth: per-marker mean / median / max 3-D error in
mm, printed beside the thesis' Table 9 and, with ``--out``, written as
markdown. Truth is read from ``NAME.json`` (geomark.synth's output: the
MarkerSet dict under ``"truth"`` or ``"truth_markers"``, or the file itself
being marker JSON) or, failing that, computed from ``NAME.lnd`` landmarks by
:func:`geomark.truth.truth_markers`.

Without ``--data`` (or with ``--procedural N``) it runs on N procedural
bodies (:mod:`geomark.synth.procedural`: ANSUR II adults' proportions, varied
arm abduction and leg spread) whose joint centres are known exactly.

Run: ``.venv/bin/python benchmarks/accuracy.py --data DIR [--out FILE.md]
[--rng N] [--n-runs R] [--limit K]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from geomark.errors import GeomarkError
from geomark.estimate import METHODS, estimate_markers
from geomark.evaluate import error_table, format_error_table
from geomark.markers import MARKER_NAMES, MarkerSet
from geomark.project import to_normalised
from geomark.synth.procedural import make_body
from geomark.units import UNIT_SCALE

#: Keys under which a synth JSON may hold the truth MarkerSet dict.
TRUTH_KEYS = ("truth", "truth_markers", "markers_truth")


def read_truth(ply):
    """Truth MarkerSet for a scan file, or None when there is none."""
    path = ply.with_suffix(".json")
    if path.exists():
        data = json.loads(path.read_text())
        for key in TRUTH_KEYS:
            if isinstance(data.get(key), dict):
                return MarkerSet.from_dict(data[key])
        if isinstance(data.get("markers"), dict):
            return MarkerSet.from_dict(data)
    lnd = ply.with_suffix(".lnd")
    if lnd.exists():
        from geomark.io import read_landmarks
        from geomark.truth import truth_markers

        return truth_markers(read_landmarks(lnd), scan=ply.name)
    return None


def scans_from_directory(data, limit):
    """(name, scan, truth) for the PLY files of ``data`` that have truth."""
    from geomark.io import read_scan

    plys = sorted(Path(data).glob("*.ply"))[: limit or None]
    for ply in plys:
        truth = read_truth(ply)
        if truth is None:
            print(f"skipped {ply.name}: no truth beside it", file=sys.stderr)
            continue
        yield ply.name, read_scan(ply), truth


def procedural_scans(n, rng):
    """(name, points, truth) for ``n`` varied procedural bodies."""
    rng = np.random.default_rng(rng)
    for i in range(n):
        body = make_body(
            250_000,
            arm_abduction=rng.uniform(15, 35),
            leg_spread=rng.uniform(0.07, 0.11),
            rng=rng,
        )
        yield f"body_{i:03d}", body.points, body.truth


def truth_heights(truth, stages):
    """(13,) float : normalised height of each truth marker in a scan's frame."""
    prepared, frame = stages.prepared, stages.frame
    in_input_units = truth.to_array() * UNIT_SCALE[truth.units] / UNIT_SCALE[prepared.units]
    return to_normalised(prepared.frame.to_caesar(in_input_units), frame)[:, 0]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="directory of *.ply scans with *.json / *.lnd truth")
    parser.add_argument(
        "--procedural", type=int, default=20, help="without --data: number of procedural bodies"
    )
    parser.add_argument("--out", help="write the table as markdown here")
    parser.add_argument("--rng", type=int, default=0)
    parser.add_argument("--n-runs", type=int, default=1, help="Monte-Carlo SOM runs")
    parser.add_argument("--limit", type=int, default=0, help="at most this many scans")
    parser.add_argument("--method", choices=sorted(METHODS), default="maier2011")
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="estimator parameter, e.g. knee_height=0.285 (repeatable)",
    )
    args = parser.parse_args(argv)
    params = {k: json.loads(v) for k, v in (p.split("=", 1) for p in args.param)}

    scans = (
        scans_from_directory(args.data, args.limit)
        if args.data
        else procedural_scans(args.procedural, args.rng)
    )
    estimated, truths, failed, seconds, heights = [], [], [], [], []
    for name, scan, truth in scans:
        start = time.perf_counter()
        try:
            markers, stages = estimate_markers(
                scan,
                method=args.method,
                rng=args.rng,
                n_runs=args.n_runs,
                return_stages=True,
                **params,
            )
        except GeomarkError as exc:
            failed.append(f"{name}: {exc}")
            continue
        seconds.append(time.perf_counter() - start)
        heights.append(truth_heights(truth, stages))
        estimated.append(markers)
        truths.append(truth)
    if not estimated:
        raise SystemExit("no scan could be evaluated: " + "; ".join(failed))
    table = error_table(estimated, truths)
    source = args.data or f"{args.procedural} procedural bodies (geomark.synth.procedural)"
    title = (
        f"maier2011 marker error, {len(estimated)} scans from {source}; "
        f"method {args.method}, rng={args.rng}, n_runs={args.n_runs}"
        + (f", {params}" if params else "")
    )
    text = format_error_table(table, title=title)
    flagged = sum(bool(f) for m in estimated for f in m.flags.values())
    text += (
        f"\n\n{flagged} of {13 * len(estimated)} markers flagged; "
        f"{len(failed)} scans failed; median {np.median(seconds):.2f} s per scan."
    )
    median = np.nanmedian(heights, axis=0)
    text += "\n\nTruth joints' median normalised height (the search heights to use): " + ", ".join(
        f"{joint} {median[MARKER_NAMES.index(f'left_{joint}')]:.3f}"
        for joint in ("ankle", "knee", "hip")
    )
    if failed:
        text += "\n\nFailed:\n" + "\n".join(f"- {f}" for f in failed)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
