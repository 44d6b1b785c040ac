"""The ``geomark`` command.

Every subcommand prints its result to stdout (marker JSON where it produces
markers). Exit codes:

- 0: done; stderr stays empty but for notes on what geomark did to read an
  input (``geomark: note: ...``, e.g. a landmark file in metres converted to
  mm) and ``synth``'s progress bar on a terminal;
- 2: bad input, reported as one line ``geomark: error: <what was expected,
  what was found>`` on stderr; argparse's own usage errors (an unknown
  option, ``--rng -1``) also exit 2, after the usage line;
- 3: an internal error, one line (set ``GEOMARK_DEBUG=1`` to see its
  traceback and the warnings of the libraries geomark uses);
- 130: interrupted (Ctrl-C);
- 141: stdout was closed early (``geomark truth s.lnd | head -1``), silently.

Output files are checked before any work starts and written only once
everything they hold has been computed, so a failed run leaves nothing
behind.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .errors import GeomarkError, InputError
from .estimate import DEFAULT_METHOD, METHODS
from .label import PRESETS
from .markers import MARKER_NAMES, MarkerSet

#: Suffixes ``--out`` accepts for marker files (what :func:`geomark.export.write_marker_file`
#: writes: marker JSON, CSV, a one-frame C3D, an OpenSim .trc).
MARKER_SUFFIXES = (".json", ".csv", ".c3d", ".trc")
#: Suffixes ``--html`` accepts.
HTML_SUFFIXES = (".html", ".htm")
#: Suffixes ``estimate --plot`` accepts: the formats matplotlib's Agg canvas writes
#: with matplotlib's own dependencies (not PGF, which needs LaTeX, nor the
#: headerless raw/rgba buffers, nor GIF/AVIF, which depend on how Pillow was built).
PLOT_SUFFIXES = (
    ".png", ".pdf", ".svg", ".svgz", ".eps", ".ps", ".jpg", ".jpeg", ".tif", ".tiff", ".webp",
)  # fmt: skip


def main(argv=None):
    """Entry point of the ``geomark`` console script; returns the exit code."""
    args = _parser().parse_args(argv)
    debug = bool(os.environ.get("GEOMARK_DEBUG"))
    try:
        with contextlib.nullcontext() if debug else _libraries_quiet():
            code = args.run(args) or 0
            # flush here, so a reader that went away is noticed inside this try
            if sys.stdout is not None:  # None when started with stdout closed (>&-)
                sys.stdout.flush()
        return code
    except GeomarkError as exc:
        _say(f"error: {exc}")
        return 2
    except KeyboardInterrupt:
        _say("interrupted")
        return 130
    except BrokenPipeError:
        # The reader (head, less) has what it wanted; stop quietly and keep
        # the interpreter's final flush from failing again on the closed pipe.
        fd = _fileno(sys.stdout)
        if fd is not None:
            os.dup2(os.open(os.devnull, os.O_WRONLY), fd)
        return 141
    except Exception as exc:
        if debug:
            raise
        _say(
            f"internal error: {type(exc).__name__}: {exc} "
            "(set GEOMARK_DEBUG=1 for the traceback and please report it)"
        )
        return 3


def _parser():
    parser = argparse.ArgumentParser(
        prog="geomark",
        description="Anthropometric joint-centre markers from 3-D body-scan point clouds.",
        epilog="Exit status: 0 done, 2 bad input (one line on stderr), 3 internal error, "
        "130 interrupted, 141 stdout closed early.",
    )
    parser.add_argument("--version", action="version", version=f"geomark {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    info = sub.add_parser("info", help="summarise a scan: points, extent, units, orientation")
    info.add_argument("scan", help="point cloud or mesh file")
    info.add_argument("--units", choices=["mm", "cm", "m"], help="declare the scan's units")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.set_defaults(run=_info)

    truth = sub.add_parser("truth", help="truth markers from a CAESAR .lnd landmark file")
    truth.add_argument("landmarks", help="CAESAR .lnd file")
    truth.add_argument("--out", help="write the markers here too (.json, .csv, .c3d, .trc)")
    truth.set_defaults(run=_truth)

    est = sub.add_parser("estimate", help="estimate the 13 markers of a scan")
    est.add_argument("scan", help="point cloud or mesh file")
    est.add_argument(
        "--method",
        default=DEFAULT_METHOD,
        help=f"estimation method: {', '.join(METHODS)} (default {DEFAULT_METHOD}; see "
        "'geomark methods')",
    )
    est.add_argument("--rng", type=_seed, default=0, help="random seed (default 0)")
    est.add_argument("--units", choices=["mm", "cm", "m"], help="declare the scan's units")
    est.add_argument("--out", help="write the markers here (.json, .csv, .c3d or .trc)")
    est.add_argument(
        "--html", help="write an interactive 3-D view (standalone HTML, works offline)"
    )
    est.add_argument(
        "--plot",
        help="write a figure of the method's stages ("
        + ", ".join(s.lstrip(".") for s in PLOT_SUFFIXES)
        + " by suffix)",
    )
    est.add_argument(
        "--truth",
        help="truth to compare with: a .lnd file, marker JSON or CSV, or a synth subject JSON",
    )
    est.add_argument(
        "--table", action="store_true", help="print a table (with errors if --truth) not JSON"
    )
    est.set_defaults(run=_estimate)

    methods = sub.add_parser("methods", help="list the estimation methods")
    methods.set_defaults(run=_methods)

    synth = sub.add_parser("synth", help="generate synthetic subjects and scans (needs [synth])")
    synth.add_argument("--n", type=_positive, default=10, help="number of subjects")
    synth.add_argument("--out", required=True, help="output directory")
    synth.add_argument(
        "--population",
        choices=["caesar", "tune", "report"],
        default="caesar",
        help="pose span, shapes and scanner mix (geomark.synth.yardstick.POPULATIONS)",
    )
    synth.add_argument("--seed", type=_seed, help="default: the population's (0 for caesar)")
    synth.add_argument("--site", choices=["north_america", "italy", "netherlands"])
    synth.add_argument(
        "--scanner", choices=["wb4", "flash"], help="default: the population's mix (caesar: wb4)"
    )
    synth.add_argument("--jobs", type=_positive, default=1, help="parallel worker processes")
    synth.set_defaults(run=_synth)

    batch = sub.add_parser(
        "batch",
        help="estimate many scans in parallel: a marker JSON each, summary.csv, errors.csv",
    )
    batch.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="scan files, folders, globs or manifest CSVs (path, subject, gender, site)",
    )
    batch.add_argument("--out", required=True, help="output folder")
    batch.add_argument(
        "--method", default=DEFAULT_METHOD, help=f"see 'geomark methods' (default {DEFAULT_METHOD})"
    )
    batch.add_argument("--workers", type=_positive, help="worker processes (default: the CPUs)")
    batch.add_argument(
        "--scheduler",
        help="'local' for a Dask LocalCluster, or tcp://HOST:PORT of a running one "
        "('dask scheduler', 'dask worker ADDRESS'); default: a local process pool",
    )
    batch.add_argument("--resume", action="store_true", help="skip scans already estimated")
    batch.add_argument("--runs", type=_positive, default=1, help="Monte-Carlo runs per scan")
    batch.add_argument("--rng", type=_seed, default=0, help="batch seed (default 0)")
    batch.add_argument("--timeout", type=float, help="seconds after which a scan is cut off")
    batch.add_argument(
        "--formats",
        default="json",
        help="files per scan, comma-separated: json (always), c3d, trc (default json)",
    )
    shown = batch.add_mutually_exclusive_group()
    shown.add_argument("--quiet", action="store_true", help="print only the final summary")
    shown.add_argument(
        "--log-json",
        action="store_true",
        help="print one JSON line per scan and a final one, no progress bar",
    )
    batch.set_defaults(run=_batch)

    exp = sub.add_parser(
        "experiment",
        help="the thesis' chapter 4 on scans with truth: errors, Monte Carlo, classification",
    )
    exp.add_argument(
        "--scans", required=True, help="folder of scans, each with <stem>.json or <stem>.lnd"
    )
    exp.add_argument("--out", required=True, help="report folder (reused: done scans are kept)")
    exp.add_argument("--runs", type=_positive, default=10, help="Monte-Carlo runs (default 10)")
    exp.add_argument(
        "--methods",
        default="maier2011",
        help="comma-separated methods (default maier2011, the thesis' chapter 4; see "
        "'geomark methods')",
    )
    exp.add_argument("--index", help="CSV of scan, gender[, site] for .lnd subjects")
    exp.add_argument("--jobs", type=_positive, default=1, help="worker processes")
    exp.add_argument(
        "--classifiers",
        default="lda,logistic",
        help="comma-separated: lda, qda, logistic, linear_svm, gradient_boosting",
    )
    exp.add_argument(
        "--synth", type=_positive, help="first make this many geomark.synth subjects in --scans"
    )
    exp.add_argument("--seed", type=_seed, default=0, help="seed of --synth (default 0)")
    exp.set_defaults(run=_experiment)

    ev = sub.add_parser(
        "evaluate",
        help="marker files against truth: error per marker, site and gender (thesis Table 9)",
    )
    ev.add_argument(
        "estimates", nargs="+", metavar="ESTIMATE", help="marker JSON or CSV files (by stem)"
    )
    ev.add_argument(
        "--truth",
        required=True,
        help="folder of <stem>.lnd or synth <stem>.json, or an index CSV (scan, gender[, site])",
    )
    ev.add_argument("--out", help="write the table here too (.csv, .md or .json)")
    ev.set_defaults(run=_evaluate)

    comp = sub.add_parser(
        "compare",
        help="segmenters side by side on the same scans: marker error, centres outside, spread",
    )
    comp.add_argument("scans", nargs="*", metavar="SCAN", help="scan files or folders of scans")
    comp.add_argument(
        "--segmenters", help="comma-separated, e.g. som,kmeans,lle,lr,forel (default: all)"
    )
    comp.add_argument("--truth", help="folder of <stem>.lnd files (default: beside the scans)")
    comp.add_argument("--seeds", type=_positive, default=5, help="seeds 0..N-1 (default 5)")
    comp.add_argument(
        "--rules", choices=sorted(PRESETS), default="thesis", help="labelling rules preset"
    )
    comp.add_argument("--centres", type=_positive, default=22, help="centres (default 22)")
    comp.add_argument("--out", help="write table.csv, table.md and a figure per scan here")
    comp.set_defaults(run=_compare)
    return parser


def _info(args):
    from .io import read_scan
    from .preprocess import prepare_scan

    scan = read_scan(args.scan, units=args.units)
    prepared = prepare_scan(scan, rng=0)
    lo, hi = scan.points.min(axis=0), scan.points.max(axis=0)
    frame = prepared.frame
    dropped = scan.metadata.get("dropped_nan_rows")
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
    if dropped is not None:
        summary["dropped_nan_rows"] = int(dropped)
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=False))
        return
    vec = lambda v: "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"  # noqa: E731
    print(f"scan           {scan.name}")
    print(f"points         {len(scan):,}")
    if dropped:
        print(f"dropped NaN    {int(dropped):,} rows")
    print(f"bounding box   {vec(lo)} .. {vec(hi)} {prepared.units}")
    print(f"units          {prepared.units}" + ("" if args.units else " (detected)"))
    print(f"up / left      {vec(frame.up)} / {vec(frame.rotation[0])}")
    print(f"confidence     {prepared.confidence:.2f}")
    print(f"stature        {prepared.stature:.0f} mm")
    print(f"removed        {prepared.removed}")


def _truth(args):
    from .export import write_marker_file
    from .truth import truth_markers

    out = _output_path("--out", args.out, MARKER_SUFFIXES, args.landmarks)
    markers = truth_markers(_read_landmarks(args.landmarks), scan=Path(args.landmarks).name)
    if out is not None:
        with _writing("--out", out):
            write_marker_file(out, markers)
    print(json.dumps(markers.to_dict(), indent=2, allow_nan=False))


def _estimate(args):
    from .estimate import estimate_markers
    from .io import read_scan

    if args.method not in METHODS:
        raise InputError(f"expected --method one of {', '.join(METHODS)}, got {args.method!r}")
    out = _output_path("--out", args.out, MARKER_SUFFIXES, args.scan, args.truth)
    plot = _output_path("--plot", args.plot, PLOT_SUFFIXES, args.scan, args.truth)
    html = _output_path("--html", args.html, HTML_SUFFIXES, args.scan, args.truth)
    scan = read_scan(args.scan, units=args.units)
    _note_dropped_rows(scan)
    truth = _read_truth(args.truth) if args.truth is not None else None
    markers, stages = estimate_markers(scan, method=args.method, rng=args.rng, return_stages=True)
    errors = None
    if truth is not None:
        from .evaluate import marker_errors

        errors = marker_errors(markers, truth)
    _write_results(markers, out, stages, truth, plot)
    if html is not None:
        from .viz import show3d

        with _writing("--html", html):
            show3d(scan, markers, truth, path=html)
    if args.table:
        _print_table(markers, errors)
        if plot is not None:
            print(f"figure: {plot}")
        return
    data = markers.to_dict()
    if errors is not None:
        data["errors_mm"] = {
            name: round(float(e), 1) if np.isfinite(e) else None
            for name, e in zip(MARKER_NAMES, errors)
        }
    print(json.dumps(data, indent=2, allow_nan=False))


def _experiment(args):
    from .classify import CLASSIFIERS
    from .experiment import find_subjects, run_experiment, summarise, write_report

    methods = [m for m in args.methods.split(",") if m]
    unknown = [m for m in methods if m not in METHODS]
    if not methods or unknown:
        raise InputError(f"expected --methods from {', '.join(METHODS)}, got {args.methods!r}")
    classifiers = [c for c in args.classifiers.split(",") if c]
    if not classifiers or set(classifiers) - set(CLASSIFIERS):
        raise InputError(
            f"expected --classifiers from {', '.join(CLASSIFIERS)}, got {args.classifiers!r}"
        )
    out = _check_output_dir(args.out)
    if args.synth:
        from .errors import require

        require("anny", "synth")
        from .synth import generate_population

        scans = _check_output_dir(args.scans)
        generate_population(args.synth, scans, seed=args.seed, n_jobs=args.jobs, progress=False)
    subjects = find_subjects(args.scans, index=args.index)
    bar = _ProgressBar(True)
    results = run_experiment(
        subjects, out, methods=methods, runs=args.runs, n_jobs=args.jobs,
        progress=lambda done, total: bar.update({"count": done, "total": total}),
    )  # fmt: skip
    bar.close()
    summary = summarise(subjects, results, classifiers=classifiers)
    paths = write_report(subjects, results, summary, out)
    for kind, path in paths.items():
        print(f"{kind:<9} {path}")


def _compare(args):
    from .compare import compare_segmenters

    out = _check_output_dir(args.out) if args.out is not None else None
    names = None if args.segmenters is None else [n for n in args.segmenters.split(",") if n]
    if names == []:
        raise InputError(f"expected --segmenters as comma-separated names, got {args.segmenters!r}")
    bar = _ProgressBar(True)
    try:
        result = compare_segmenters(
            args.scans, names=names, truth=args.truth, seeds=range(args.seeds),
            rules=args.rules, n_centres=args.centres,
            progress=lambda done, total: bar.update({"count": done, "total": total}),
        )  # fmt: skip
    finally:
        bar.close()
    table = result.to_markdown()
    print(table)
    if out is None:
        return
    from .viz import plot_segmenter_comparison

    with _writing("--out", out):
        out.mkdir(parents=True, exist_ok=True)
        result.write_csv(out / "table.csv")
        (out / "table.md").write_text(table + "\n", encoding="utf-8")
        for scan in result.scans:
            plot_segmenter_comparison(scan, path=out / f"{scan.scan}.png")
    print(f"wrote table.csv, table.md and {len(result.scans)} figures to {out}")


def _evaluate(args):
    from .evaluate import evaluate_files, format_evaluation, write_evaluation

    out = _output_path("--out", args.out, (".csv", ".md", ".json"), *args.estimates)
    result = evaluate_files(args.estimates, args.truth)
    if out is not None:
        with _writing("--out", out):
            write_evaluation(result, out)
    print(format_evaluation(result))


def _methods(args):
    width = max(map(len, METHODS))
    for name, entry in METHODS.items():
        print(f"{name:<{width}}  {entry.description}")


def _synth(args):
    from .errors import require

    out = _check_output_dir(args.out)
    require("anny", "synth")
    from .synth import generate_population

    outputs = generate_population(
        args.n,
        out,
        seed=args.seed,
        site=args.site,
        scanner=args.scanner,
        n_jobs=args.jobs,
        progress=sys.stderr is not None and sys.stderr.isatty(),
        population=args.population,
    )
    print(f"wrote {len(outputs)} subjects to {out}")


def _batch(args):
    from .batch import run_batch

    out = _check_output_dir(args.out)
    if args.timeout is not None and not args.timeout > 0:
        raise InputError(f"expected --timeout as positive seconds, got {args.timeout}")
    bar = _ProgressBar(enabled=not (args.quiet or args.log_json))

    def progress(event):
        if args.log_json:
            print(json.dumps(event), flush=True)
        bar.update(event)

    try:
        result = run_batch(
            args.inputs,
            out,
            method=args.method,
            workers=args.workers,
            scheduler=args.scheduler,
            resume=args.resume,
            runs=args.runs,
            seed=args.rng,
            timeout=args.timeout,
            formats=args.formats.split(","),
            progress=progress,
        )
    finally:
        bar.close()
    totals = {
        "done": result.done,
        "skipped": result.skipped,
        "failed": result.failed,
        "total": result.total,
        "seconds": round(result.seconds, 2),
        "scans_per_second": round(result.scans_per_second, 3),
        "summary": str(result.summary),
        "errors": str(result.errors),
    }
    if args.log_json:
        print(json.dumps({"final": totals}))
    else:
        print(
            f"done {result.done}, skipped {result.skipped}, failed {result.failed} of "
            f"{result.total} in {result.seconds:.1f} s ({result.scans_per_second:.2f} scans/s); "
            f"summary {result.summary}"
        )
    if result.failed:
        raise InputError(
            f"expected every scan to be estimated, got {result.failed} failed: see {result.errors}"
        )


class _ProgressBar:
    """tqdm's bar (rate, ETA) on a terminal's stderr; a plain counter line without tqdm."""

    def __init__(self, enabled):
        self.bar = None
        self.enabled = enabled and sys.stderr is not None and sys.stderr.isatty()
        self.start = None

    def update(self, event):
        if not self.enabled:
            return
        if self.bar is None:
            try:
                from tqdm import tqdm
            except ImportError:
                tqdm = None
            self.start = time.perf_counter()
            self.bar = tqdm and tqdm(total=event["total"], unit="scan", file=sys.stderr)
        if self.bar:
            self.bar.update(1)
            return
        count, total = event["count"], event["total"]
        rate = count / max(time.perf_counter() - self.start, 1e-9)
        eta = (total - count) / rate
        sys.stderr.write(f"\r{count}/{total} scans, {rate:.2f} scans/s, ETA {eta:.0f} s")

    def close(self):
        if self.bar:
            self.bar.close()
        elif self.enabled and self.start is not None:
            sys.stderr.write("\n")


# --- helpers -----------------------------------------------------------------


def _say(message):
    # one line, whatever a library put in the message; print(file=None) would
    # write to stdout, so nothing is said when stderr was closed at start
    if sys.stderr is not None:
        print("geomark: " + " ".join(str(message).split()), file=sys.stderr)


@contextlib.contextmanager
def _libraries_quiet():
    """Keep what the libraries geomark uses print off the terminal while a command runs.

    Their warnings (NumPy on degenerate clouds, matplotlib), log records
    (matplotlib, trimesh) and what their C code writes straight to file
    descriptors 1 and 2 (Open3D, RPly) are not the user's to act on: bad
    input gets its own one-line error. The descriptors go to /dev/null;
    ``sys.stdout`` and ``sys.stderr``, where geomark writes results, errors
    and progress bars, are moved to copies of them.
    """
    quiet = logging.NullHandler()
    logging.getLogger().addHandler(quiet)  # no "last resort" printing of log records
    moved = []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for fd, name in ((1, "stdout"), (2, "stderr")):
                try:
                    kept = os.dup(fd)
                except OSError:
                    continue  # closed when geomark started (>&-)
                stream = getattr(sys, name)
                on_fd = _fileno(stream) == fd
                if on_fd:
                    stream.flush()
                    sys_stream = os.fdopen(
                        kept, "w", encoding=stream.encoding, errors=stream.errors
                    )
                    setattr(sys, name, sys_stream)
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, fd)
                os.close(devnull)
                moved.append((fd, name, stream if on_fd else None, kept))
            yield
    finally:
        logging.getLogger().removeHandler(quiet)
        for fd, name, stream, kept in reversed(moved):
            if stream is not None:
                # a closed pipe was already reported by the flush in main()
                with contextlib.suppress(BrokenPipeError):
                    getattr(sys, name).flush()
            os.dup2(kept, fd)
            if stream is not None:
                with contextlib.suppress(BrokenPipeError):
                    getattr(sys, name).close()  # closes ``kept``
                setattr(sys, name, stream)
            else:
                os.close(kept)


def _fileno(stream):
    try:
        return stream.fileno()
    except (AttributeError, OSError, ValueError):
        return None  # None (closed at start), or no descriptor (StringIO, pytest's capture)


def _integer(minimum, what):
    """An argparse type: an int of at least ``minimum``, else a one-line usage error."""

    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


_seed = _integer(0, "a non-negative integer seed")
_positive = _integer(1, "a positive integer")


def _output_path(option, value, suffixes, *inputs):
    """The checked path given to an output option, or None when it was not given.

    Checked before any work is done: a writable place, an allowed suffix, and
    not one of the command's own input files (``scan.csv --out scan.csv``).
    """
    from .io import check_output_path

    if value is None:
        return None
    path = check_output_path(value, what=f"{option} file", suffixes=suffixes)
    for given in inputs:
        if given is not None and path.exists() and Path(given).exists():
            if path.samefile(given):
                raise InputError(f"expected {option} to name a new file, got the input {given}")
    return path


def _check_output_dir(path):
    """``path`` as a directory ``synth`` can create or write into, else InputError."""
    if not path:
        raise InputError("expected --out as a directory, got ''")
    path = Path(path)
    if (path.exists() or path.is_symlink()) and not path.is_dir():
        raise InputError(f"expected --out as a directory, got an existing file: {path}")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise InputError(f"expected --out inside a directory, got {existing} which is a file")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise InputError(f"expected --out in a writable place, got a read-only {existing}")
    return path


def _note_dropped_rows(scan):
    dropped = scan.metadata.get("dropped_nan_rows", 0)
    if dropped:
        _say(
            f"note: dropped {dropped:,} rows with NaN coordinates (missing returns) of "
            f"{dropped + len(scan):,} in {scan.name}"
        )


def _read_landmarks(path):
    """Landmarks of a .lnd file; what the reader changed to read it is said as a note."""
    from .io import read_landmarks

    landmarks = read_landmarks(path)
    for note in landmarks.notes:
        _say(f"note: {note}")
    return landmarks


def _read_truth(path):
    from .io import read_json, read_markers
    from .truth import truth_markers
    from .units import check_units

    suffix = Path(path).suffix.lower()
    if suffix == ".lnd":
        return truth_markers(_read_landmarks(path))
    if suffix == ".csv":
        return read_markers(path)
    data = read_json(path)
    if isinstance(data, dict) and isinstance(data.get("truth"), dict):
        data = data["truth"]
    truth = MarkerSet.from_dict(data)
    check_units(truth.units)
    return truth


def _write_results(markers, out, stages, truth, plot):
    """Write the figure and the marker file of an estimate: a failure leaves neither.

    The figure, the likelier of the two to fail, is rendered to a temporary
    file beside its target first; the marker file is then written (itself
    through a temporary name) and the figure renamed into place, the only
    step after the marker file and one that cannot run out of space.
    """
    from .export import write_marker_file

    staged = None
    try:
        if plot is not None:
            from .viz import plot_stages

            staged = plot.with_name(f".{plot.stem}.{os.getpid()}.tmp{plot.suffix}")
            with _writing("--plot", plot):
                plot_stages(stages, truth=truth, path=staged)
        if out is not None:
            with _writing("--out", out):
                write_marker_file(out, markers)
        if staged is not None:
            with _writing("--plot", plot):
                staged.replace(plot)
    finally:
        if staged is not None:
            staged.unlink(missing_ok=True)


@contextlib.contextmanager
def _writing(option, path):
    """Turn an OSError while writing an output (disk full...) into a one-line InputError."""
    try:
        yield
    except OSError as exc:
        if isinstance(exc, GeomarkError):
            raise
        reason = exc.strerror or type(exc).__name__
        raise InputError(f"expected to write {option} {path}, got: {reason}") from None


def _print_table(markers, errors):
    unit = markers.units
    print(f"{markers.scan}: {markers.method}, {markers.seconds:.2f} s, units {unit}")
    radii = markers.uncertainty
    head = f"{'marker':<15}{'x':>10}{'y':>10}{'z':>10}"
    head += f"{'r68 ' + unit:>10}" if radii else ""
    print(head + ("  error mm" if errors is not None else "") + "  flags")
    for i, name in enumerate(MARKER_NAMES):
        x, y, z = markers[name]
        row = f"{name:<15}{x:10.1f}{y:10.1f}{z:10.1f}"
        if radii:
            row += f"{radii.get(name, float('nan')):10.1f}"
        if errors is not None:
            row += f"{errors[i]:10.1f}"
        print(row + "  " + ",".join(markers.flags[name]))
    if errors is not None:
        print(f"{'mean':<{55 if radii else 45}}{np.nanmean(errors):10.1f}")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
