"""The ``geomark`` command.

Every subcommand prints its result to stdout (marker JSON where it produces
markers) and reports bad input as one line on stderr with a non-zero exit:
2 for bad input, 3 for an internal error (set ``GEOMARK_DEBUG=1`` to see its
traceback), 130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from .errors import GeomarkError, InputError
from .markers import MARKER_NAMES, MarkerSet


def main(argv=None):
    """Entry point of the ``geomark`` console script; returns the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args) or 0
    except GeomarkError as exc:
        print(f"geomark: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("geomark: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("GEOMARK_DEBUG"):
            raise
        print(
            f"geomark: internal error: {type(exc).__name__}: {exc} "
            "(set GEOMARK_DEBUG=1 for the traceback and please report it)",
            file=sys.stderr,
        )
        return 3


def _parser():
    parser = argparse.ArgumentParser(
        prog="geomark",
        description="Anthropometric joint-centre markers from 3-D body-scan point clouds.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    info = sub.add_parser("info", help="summarise a scan: points, extent, units, orientation")
    info.add_argument("scan", help="point cloud or mesh file")
    info.add_argument("--units", choices=["mm", "cm", "m"], help="declare the scan's units")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.set_defaults(run=_info)

    truth = sub.add_parser("truth", help="truth markers from a CAESAR .lnd landmark file")
    truth.add_argument("landmarks", help="CAESAR .lnd file")
    truth.add_argument("--out", help="write the marker JSON (or .csv) here too")
    truth.set_defaults(run=_truth)

    est = sub.add_parser("estimate", help="estimate the 13 markers of a scan")
    est.add_argument("scan", help="point cloud or mesh file")
    est.add_argument("--method", default="maier2011", help="estimation method (maier2011)")
    est.add_argument("--rng", type=int, default=0, help="random seed (default 0)")
    est.add_argument("--units", choices=["mm", "cm", "m"], help="declare the scan's units")
    est.add_argument("--out", help="write the marker JSON (or .csv) here")
    est.add_argument("--plot", help="write a figure of the method's stages (PNG)")
    est.add_argument(
        "--truth", help="truth to compare with: a .lnd file, marker JSON or a synth subject JSON"
    )
    est.add_argument(
        "--table", action="store_true", help="print a table (with errors if --truth) not JSON"
    )
    est.set_defaults(run=_estimate)

    synth = sub.add_parser("synth", help="generate synthetic subjects and scans (needs [synth])")
    synth.add_argument("--n", type=int, default=10, help="number of subjects")
    synth.add_argument("--out", required=True, help="output directory")
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--site", choices=["north_america", "italy", "netherlands"])
    synth.add_argument("--scanner", choices=["wb4", "flash"], default="wb4")
    synth.add_argument("--jobs", type=int, default=1, help="parallel worker processes")
    synth.set_defaults(run=_synth)
    return parser


def _info(args):
    from .io import read_scan
    from .preprocess import prepare_scan

    scan = read_scan(args.scan, units=args.units)
    prepared = prepare_scan(scan, rng=0)
    lo, hi = scan.points.min(axis=0), scan.points.max(axis=0)
    frame = prepared.frame
    summary = {
        "scan": scan.name,
        "points": len(scan),
        "bounding_box": {"min": lo.tolist(), "max": hi.tolist()},
        "units": prepared.units,
        "up": frame.up.tolist(),
        "left": frame.rotation[0].tolist(),
        "back": frame.rotation[1].tolist(),
        "orientation_confidence": round(prepared.confidence, 3),
        "stature_mm": round(prepared.stature, 1),
        "removed": prepared.removed,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return
    vec = lambda v: "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"  # noqa: E731
    print(f"scan           {scan.name}")
    print(f"points         {len(scan):,}")
    print(f"bounding box   {vec(lo)} .. {vec(hi)} {prepared.units}")
    print(f"units          {prepared.units}" + ("" if args.units else " (detected)"))
    print(f"up / left      {vec(frame.up)} / {vec(frame.rotation[0])}")
    print(f"confidence     {prepared.confidence:.2f}")
    print(f"stature        {prepared.stature:.0f} mm")
    print(f"removed        {prepared.removed}")


def _truth(args):
    from .io import read_landmarks, write_markers
    from .truth import truth_markers

    markers = truth_markers(read_landmarks(args.landmarks), scan=Path(args.landmarks).name)
    if args.out:
        write_markers(args.out, markers)
    print(markers.to_json(indent=2))


def _estimate(args):
    from .estimate import estimate_markers
    from .io import read_scan, write_markers

    scan = read_scan(args.scan, units=args.units)
    truth = _read_truth(args.truth) if args.truth else None
    started = time.perf_counter()
    markers, stages = estimate_markers(scan, method=args.method, rng=args.rng, return_stages=True)
    markers.seconds = time.perf_counter() - started
    if args.out:
        write_markers(args.out, markers)
    if args.plot:
        from .viz import plot_stages

        plot_stages(stages, truth=truth, path=args.plot)
    errors = None
    if truth is not None:
        from .evaluate import marker_errors

        errors = marker_errors(markers, truth)
    if args.table:
        _print_table(markers, errors)
        if args.plot:
            print(f"figure: {args.plot}")
        return
    data = markers.to_dict()
    if errors is not None:
        data["errors_mm"] = {name: round(float(e), 1) for name, e in zip(MARKER_NAMES, errors)}
    print(json.dumps(data, indent=2))


def _read_truth(path):
    from .io import read_json, read_landmarks
    from .truth import truth_markers

    if Path(path).suffix.lower() == ".lnd":
        return truth_markers(read_landmarks(path))
    data = read_json(path)
    if isinstance(data, dict) and isinstance(data.get("truth"), dict):
        data = data["truth"]
    return MarkerSet.from_dict(data)


def _print_table(markers, errors):
    unit = markers.units
    print(f"{markers.scan}: {markers.method}, {markers.seconds:.2f} s, units {unit}")
    head = f"{'marker':<15}{'x':>10}{'y':>10}{'z':>10}"
    print(head + ("  error mm" if errors is not None else "") + "  flags")
    for i, name in enumerate(MARKER_NAMES):
        x, y, z = markers[name]
        row = f"{name:<15}{x:10.1f}{y:10.1f}{z:10.1f}"
        if errors is not None:
            row += f"{errors[i]:10.1f}"
        print(row + "  " + ",".join(markers.flags[name]))
    if errors is not None:
        print(f"{'mean':<45}{np.nanmean(errors):10.1f}")


def _synth(args):
    from .errors import require

    if args.n < 1:
        raise InputError(f"expected --n of at least 1, got {args.n}")
    require("anny", "synth")
    from .synth import generate_population

    outputs = generate_population(
        args.n, args.out, seed=args.seed, site=args.site, scanner=args.scanner, n_jobs=args.jobs
    )
    print(f"wrote {len(outputs)} subjects to {args.out}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
