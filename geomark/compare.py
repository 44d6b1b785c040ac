"""Segmenters side by side: the same scans, projection, hull, labelling and truth for each.

:func:`compare_segmenters` runs every segmenter of a registry (by default
:data:`geomark.cluster.SEGMENTERS`: SOM, k-means, LLE, Litinskii–Romanov,
FOREL) on every scan with several seeds, with everything else held fixed:
one preprocessing, projection, alpha hull and medial axis per scan, shared by
all segmenters; the same hull pruning (:func:`geomark.pipeline.segment`),
labelling rules (:func:`geomark.pipeline.label`) and lift to 3-D
(:func:`geomark.pipeline.lift`). Per scan and segmenter it measures

* the marker error against truth (a ``<stem>.json`` subject or ``<stem>.lnd``
  landmarks beside the scan or in a truth folder,
  :func:`geomark.experiment.subject_truth`), mm, per marker and
  its mean over the markers, each the mean over the seeds of one run's error
  (:func:`geomark.evaluate.marker_errors`);
* the share of centres outside the body, i.e. outside the alpha hull (holes
  included: the gaps closed off between arm and torso are not body);
* the spread over seeds: per marker the RMS 3-D distance of the seeds'
  markers to their mean, mm;
* the segmenter's run time (median over seeds) and its number of centres.

A segmenter that fails on a scan (raises, or leaves too few body parts for
the labelling: :class:`~geomark.errors.NotAHumanScanError`) has that run
recorded as failed with its one-line reason, and the comparison goes on.

Examples
--------
>>> from sklearn.cluster import KMeans
>>> from geomark.cluster import SOM1D
>>> registry = {"som": lambda n_centres=22: SOM1D(n_nodes=n_centres)}
>>> result = compare_segmenters(["data_samples/subject_001.ply"], segmenters=registry, seeds=[0])
>>> row = result.rows()[0]
>>> row["scan"], row["segmenter"], row["n_centres"], row["failed"]
('subject_001', 'som', 22.0, 0)
"""

from __future__ import annotations

import csv
import dataclasses
import math
import numbers
import time
import typing
from pathlib import Path

import numpy as np

from . import pipeline
from ._validation import check_positive_int
from .errors import InputError
from .evaluate import marker_errors
from .experiment import SCAN_SUFFIXES
from .label import PRESETS, as_rules
from .markers import MARKER_NAMES
from .units import mm_per_unit

#: At most this many projected points are kept per scan for its figure.
PREVIEW_POINTS = 20_000
#: Seed of the preprocessing (its outlier removal samples the cloud).
PREPROCESS_SEED = 0
#: Columns of :meth:`Comparison.summary`: heading and format in the markdown table.
SUMMARY_COLUMNS = {
    "segmenter": ("segmenter", "{}"),
    "scans": ("scans", "{}"),
    "failed_runs": ("failed runs", "{}"),
    "error_mean": ("error mean (mm)", "{:.1f}"),
    "error_median": ("error median", "{:.1f}"),
    "outside_mean": ("outside mean", "{:.1%}"),
    "outside_median": ("outside median", "{:.1%}"),
    "spread_mean": ("spread mean (mm)", "{:.1f}"),
    "spread_median": ("spread median", "{:.1f}"),
    "seconds_median": ("time median (s)", "{:.3f}"),
    "centres_mean": ("centres mean", "{:.1f}"),
}


def compare_segmenters(
    scans,
    *,
    segmenters=None,
    names=None,
    truth=None,
    seeds=range(5),
    rules="thesis",
    n_centres=22,
    progress=None,
):
    """Run segmenters on the same scans with everything else fixed, and measure them.

    Parameters
    ----------
    scans : sequence of str, Path or geomark.io.Scan
        Scan files, folders of scans (:data:`SCAN_SUFFIXES`, sorted) or
        scans already read; their file stems name them and must differ.
    segmenters : mapping of str to callable, optional
        Name to factory ``f(n_centres=22) -> unfitted segmenter`` (anything
        :func:`geomark.pipeline.segment` fits); :data:`geomark.cluster.SEGMENTERS`
        by default.
    names : sequence of str, optional
        The segmenters to run, in this order; all of ``segmenters`` by default.
    truth : str or Path, optional
        Folder of ``<stem>.lnd`` landmark (or geomark.synth ``<stem>.json``)
        files; by default those beside each scan file. Scans without one get
        no errors (``nan``).
    seeds : iterable of int
        One run per seed (non-negative, distinct); the spread needs two.
    rules : LabelRules or str
        Labelling rules or a preset's name: the thesis' by default, whose
        markers come from the centres (geomark's mostly follow the medial
        axis, which no segmenter changes).
    n_centres : int
        Centres asked of every segmenter (thesis §3.3.2: 22).
    progress : callable, optional
        Called with (done, total) after every scan.

    Returns
    -------
    Comparison

    Raises
    ------
    InputError
        No scans, a name not in the registry, bad seeds or ``n_centres``, a
        missing truth folder, two scans of one name; ScanReadError and the
        errors of the preprocessing for a scan that cannot be read or is no
        body (those are the input's, not a segmenter's).
    """
    registry = _registry(segmenters)
    names = _names(names, registry)
    seeds = _seeds(seeds)
    n_centres = check_positive_int(n_centres, "n_centres")
    rules = as_rules(rules)
    for name in names:
        registry[name](n_centres=n_centres)  # a factory that refuses its arguments fails here
    sources = expand_scans(scans)
    truth_dir = None if truth is None else Path(truth)
    if truth_dir is not None and not truth_dir.is_dir():
        raise InputError(f"expected truth as a folder of .lnd files, got no folder {truth}")
    results = []
    for done, source in enumerate(sources, start=1):
        scan = _read(source)
        markers = _truth(source, scan, truth_dir)
        results.append(_compare_scan(scan, markers, registry, names, seeds, rules, n_centres))
        if progress is not None:
            progress(done, len(sources))
    return Comparison(tuple(results), tuple(names), seeds, rules)


def expand_scans(scans):
    """The scans of :func:`compare_segmenters`: folders replaced by their scan files.

    Raises
    ------
    InputError
        No scan at all, a path that does not exist, a folder without scans, or
        two scans of one name.
    """
    if isinstance(scans, (str, Path)) or not hasattr(scans, "__iter__"):
        scans = [scans]
    sources = []
    for scan in scans:
        if isinstance(scan, (str, Path)) and Path(scan).is_dir():
            found = sorted(p for p in Path(scan).iterdir() if p.suffix.lower() in SCAN_SUFFIXES)
            if not found:
                raise InputError(f"expected scans ({', '.join(SCAN_SUFFIXES)}) in {scan}, got none")
            sources += found
        elif isinstance(scan, (str, Path)) and not Path(scan).is_file():
            raise InputError(f"expected a scan file or a folder of scans, got no such file: {scan}")
        else:
            sources.append(scan)
    if not sources:
        raise InputError("expected at least one scan, got none")
    stems = [_stem(source) for source in sources]
    twice = sorted({stem for stem in stems if stems.count(stem) > 1})
    if twice:
        raise InputError(f"expected scans of distinct names, got {', '.join(twice)} twice")
    return sources


@dataclasses.dataclass(frozen=True)
class SegmenterRun:
    """One seed of one segmenter on one scan.

    Attributes
    ----------
    seed : int
    centres : (k, 2) float or None
        The centres in the normalised coronal space; None when the segmenter failed.
    outside : (k,) bool or None
        Centres outside the alpha hull (pruned before labelling).
    seconds : float
        Wall time of the segmentation (fit and pruning); ``nan`` when it failed.
    markers : MarkerSet or None
        The lifted markers in the scan's frame and units; None when it failed.
    errors : (13,) float
        Distance to truth, mm; ``nan`` without truth or markers.
    failure : str
        Why the run gave no markers (``"NotAHumanScanError: ..."``); empty when it did.
    """

    seed: int
    centres: np.ndarray | None
    outside: np.ndarray | None
    seconds: float
    markers: object
    errors: np.ndarray
    failure: str = ""


@dataclasses.dataclass(frozen=True)
class SegmenterResult:
    """One segmenter on one scan: its runs and their measures.

    Attributes
    ----------
    segmenter : str
    runs : tuple of SegmenterRun
        One per seed.
    """

    segmenter: str
    runs: tuple

    @property
    def labelled(self):
        """list of SegmenterRun : the runs that gave markers."""
        return [run for run in self.runs if run.markers is not None]

    @property
    def failures(self):
        """list of str : the distinct reasons of the failed runs."""
        return list(dict.fromkeys(run.failure for run in self.runs if run.failure))

    @property
    def marker_errors(self):
        """(13,) float : per marker, the mean over the labelled runs of its error, mm."""
        errors = np.array([run.errors for run in self.labelled]).reshape(-1, len(MARKER_NAMES))
        return _column_means(errors)

    @property
    def error(self):
        """float : the mean of :attr:`marker_errors` over the markers, mm."""
        return _mean(self.marker_errors)

    @property
    def marker_spread(self):
        """(13,) float : per marker, RMS distance of the runs' markers to their mean, mm.

        ``nan`` with fewer than two labelled runs.
        """
        runs = self.labelled
        if len(runs) < 2:
            return np.full(len(MARKER_NAMES), np.nan)
        points = np.array([run.markers.to_array() * mm_per_unit(run.markers.units) for run in runs])
        deviation = np.linalg.norm(points - points.mean(axis=0), axis=2)
        return np.sqrt((deviation**2).mean(axis=0))

    @property
    def spread(self):
        """float : the mean of :attr:`marker_spread` over the markers, mm."""
        return _mean(self.marker_spread)

    @property
    def outside_share(self):
        """float : share of centres outside the body, mean over the runs that segmented."""
        return _mean([run.outside.mean() for run in self.runs if run.outside is not None])

    @property
    def seconds(self):
        """float : median segmentation time over the runs, s."""
        return _median([run.seconds for run in self.runs])

    @property
    def n_centres(self):
        """float : median number of centres over the runs that segmented."""
        return _median([len(run.centres) for run in self.runs if run.centres is not None])


@dataclasses.dataclass(frozen=True)
class ScanComparison:
    """Every segmenter on one scan, and what they shared.

    Attributes
    ----------
    scan : str
        The scan's name (file stem).
    points2d : (m, 2) float
        The shared projection (normalised height, lateral), thinned to at most
        :data:`PREVIEW_POINTS` points for figures.
    hull : geomark.pipeline.Hull
        The shared alpha hull.
    truth : MarkerSet or None
    results : dict of str to SegmenterResult
    """

    scan: str
    points2d: np.ndarray
    hull: pipeline.Hull
    truth: object
    results: dict


@dataclasses.dataclass(frozen=True)
class Comparison:
    """The result of :func:`compare_segmenters`.

    Attributes
    ----------
    scans : tuple of ScanComparison
    names : tuple of str
        The segmenters, in order.
    seeds : tuple of int
    rules : LabelRules
    """

    scans: tuple
    names: tuple
    seeds: tuple
    rules: object

    def rows(self):
        """One dict per scan and segmenter: the measures and the per-marker errors.

        Keys: ``scan``, ``segmenter``, ``runs``, ``failed``, ``n_centres``,
        ``outside_share``, ``seconds``, ``error_mm``, ``spread_mm``,
        ``error_<marker>`` (mm, one per marker), ``failure`` (the reasons,
        ``"; "``-joined).
        """
        rows = []
        for scan in self.scans:
            for name in self.names:
                result = scan.results[name]
                row = {
                    "scan": scan.scan,
                    "segmenter": name,
                    "runs": len(result.runs),
                    "failed": len(result.runs) - len(result.labelled),
                    "n_centres": result.n_centres,
                    "outside_share": result.outside_share,
                    "seconds": result.seconds,
                    "error_mm": result.error,
                    "spread_mm": result.spread,
                }
                row |= {f"error_{m}": e for m, e in zip(MARKER_NAMES, result.marker_errors)}
                rows.append(row | {"failure": "; ".join(result.failures)})
        return rows

    def summary(self):
        """Per segmenter, the mean and median over the scans (keys: :data:`SUMMARY_COLUMNS`).

        ``scans`` counts the scans where at least one run gave markers,
        ``failed_runs`` the runs that gave none; errors and spreads are over
        the scans that have them, times (s) over all.
        """
        table = []
        for name in self.names:
            results = [scan.results[name] for scan in self.scans]
            runs = sum(len(r.runs) for r in results)
            failed = sum(len(r.runs) - len(r.labelled) for r in results)
            errors, spreads = [r.error for r in results], [r.spread for r in results]
            outside = [r.outside_share for r in results]
            table.append(
                {
                    "segmenter": name,
                    "scans": sum(bool(r.labelled) for r in results),
                    "failed_runs": f"{failed}/{runs}",
                    "error_mean": _mean(errors),
                    "error_median": _median(errors),
                    "outside_mean": _mean(outside),
                    "outside_median": _median(outside),
                    "spread_mean": _mean(spreads),
                    "spread_median": _median(spreads),
                    "seconds_median": _median([r.seconds for r in results]),
                    "centres_mean": _mean([r.n_centres for r in results]),
                }
            )
        return table

    def marker_summary(self):
        """dict of segmenter to (13,) float: per marker, the mean error over the scans, mm."""
        return {
            name: _column_means(np.array([scan.results[name].marker_errors for scan in self.scans]))
            for name in self.names
        }

    def to_markdown(self):
        """The summary, the per-marker errors and the failures as markdown."""
        lines = [
            f"{len(self.scans)} scans, seeds {_seed_text(self.seeds)}, "
            f"labelling rules {_rules_name(self.rules)}",
            "",
            "| " + " | ".join(heading for heading, _ in SUMMARY_COLUMNS.values()) + " |",
            "|---|" + "---:|" * (len(SUMMARY_COLUMNS) - 1),
        ]
        for row in self.summary():
            cells = [_cell(row[key], form) for key, (_, form) in SUMMARY_COLUMNS.items()]
            lines.append("| " + " | ".join(cells) + " |")
        lines += ["", "Mean error per marker over the scans (mm):", ""]
        lines += ["| marker | " + " | ".join(self.names) + " |"]
        lines += ["|---|" + "---:|" * len(self.names)]
        by_marker = self.marker_summary()
        for i, marker in enumerate(MARKER_NAMES):
            cells = [_cell(by_marker[name][i], "{:.1f}") for name in self.names]
            lines.append(f"| {marker} | " + " | ".join(cells) + " |")
        failures = [
            f"- {scan.scan}, {name}: {reason}"
            for scan in self.scans
            for name in self.names
            for reason in scan.results[name].failures
        ]
        if failures:
            lines += ["", "Failed runs:", "", *failures]
        return "\n".join(lines)

    def write_csv(self, path):
        """Write :meth:`rows` to ``path`` as CSV (numbers to 4 decimals, empty for nan)."""
        rows = self.rows()
        with open(path, "w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            for row in rows:
                writer.writerow({key: _csv_value(value) for key, value in row.items()})


# --- helpers -----------------------------------------------------------------


def _compare_scan(scan, truth, registry, names, seeds, rules, n_centres):
    """Every segmenter and seed on one scan, sharing its stages."""
    prepared = pipeline.preprocess(scan, rng=PREPROCESS_SEED)
    projection = pipeline.project(prepared)
    outline = pipeline.hull(projection.points2d)
    graph = pipeline.skeleton(outline)
    shared = _Shared(_stem(scan), prepared, projection, outline, graph, rules, truth)
    results = {
        name: SegmenterResult(
            name,
            tuple(_run(registry[name](n_centres=n_centres), seed, name, shared) for seed in seeds),
        )
        for name in names
    }
    step = max(1, len(projection.points2d) // PREVIEW_POINTS)
    preview = projection.points2d[::step].copy()
    return ScanComparison(shared.scan, preview, outline, truth, results)


class _Shared(typing.NamedTuple):
    """What every segmenter on one scan shares."""

    scan: str
    prepared: object
    projection: pipeline.Projection
    outline: pipeline.Hull
    graph: object
    rules: object
    truth: object


def _run(segmenter, seed, name, shared):
    """One seed of one segmenter on the ``shared`` stages.

    Whatever fails - the segmenter (any exception: it is third-party code),
    or the labelling of its centres - is recorded as the run's failure with
    its type, so a comparison of many scans is not stopped by one and the
    table shows it.
    """
    projection, outline = shared.projection, shared.outline
    nan_errors = np.full(len(MARKER_NAMES), np.nan)
    start = time.perf_counter()
    try:
        segmentation = pipeline.segment(projection.points2d, segmenter, outline, rng=seed)
    except Exception as exc:
        return SegmenterRun(seed, None, None, math.nan, None, nan_errors, _reason(exc))
    seconds = time.perf_counter() - start
    centres, outside = segmentation.centres, ~segmentation.centre_keep
    try:
        labelling = pipeline.label(segmentation, shared.graph, outline, shared.rules)
        lifted = pipeline.lift(labelling.to_array(), projection, outline)
    except Exception as exc:
        return SegmenterRun(seed, centres, outside, seconds, None, nan_errors, _reason(exc))
    runs = [pipeline.Run(segmentation, labelling)]
    markers = pipeline.marker_set(shared.prepared, runs, lifted, method=name, scan=shared.scan)
    errors = nan_errors if shared.truth is None else marker_errors(markers, shared.truth)
    return SegmenterRun(seed, centres, outside, seconds, markers, errors)


def _registry(segmenters):
    if segmenters is None:
        try:
            from .cluster import SEGMENTERS
        except ImportError:
            raise InputError(
                "expected the segmenter registry geomark.cluster.SEGMENTERS, got none in this "
                "geomark; pass segmenters= explicitly"
            ) from None
        segmenters = SEGMENTERS
    if not hasattr(segmenters, "keys") or not all(callable(f) for f in segmenters.values()):
        raise InputError(
            f"expected segmenters as a mapping of name to factory, got {type(segmenters).__name__}"
        )
    return segmenters


def _names(names, registry):
    if names is None:
        names = list(registry)
    elif isinstance(names, str):
        names = [names]
    names = list(names)
    unknown = [name for name in names if name not in registry]
    if not names or unknown:
        raise InputError(
            f"expected segmenters from {', '.join(registry)}, got {', '.join(map(str, unknown))}"
            if unknown
            else f"expected at least one segmenter from {', '.join(registry)}, got none"
        )
    if len(set(names)) < len(names):
        raise InputError(f"expected each segmenter once, got {', '.join(names)}")
    return names


def _seeds(seeds):
    seeds = list(seeds) if hasattr(seeds, "__iter__") else [seeds]
    bad = [s for s in seeds if not isinstance(s, numbers.Integral) or isinstance(s, bool) or s < 0]
    if not seeds or bad or len(set(seeds)) < len(seeds):
        raise InputError(f"expected distinct non-negative integer seeds, got {seeds}")
    return tuple(int(s) for s in seeds)


def _read(source):
    from .io import Scan, read_scan

    return source if isinstance(source, Scan) else read_scan(source)


def _truth(source, scan, truth_dir):
    """The truth markers in ``truth_dir`` or beside the scan file
    (:func:`geomark.experiment.subject_truth`), or None."""
    from .experiment import subject_truth

    if truth_dir is not None:
        base = truth_dir / _stem(scan)
    elif isinstance(source, (str, Path)):
        base = Path(source).with_suffix("")
    else:
        return None
    found = subject_truth(base)
    return None if found is None else found[0]


def _stem(source):
    """A scan's name: the stem of its file (or of the Scan's name)."""
    return Path(source if isinstance(source, (str, Path)) else source.name).stem or "scan"


def _reason(exc):
    return f"{type(exc).__name__}: " + " ".join(str(exc).split())


def _finite(values):
    values = np.asarray(values, dtype=np.float64).ravel()
    return values[np.isfinite(values)]


def _mean(values):
    values = _finite(values)
    return float(values.mean()) if len(values) else math.nan


def _median(values):
    values = _finite(values)
    return float(np.median(values)) if len(values) else math.nan


def _column_means(array):
    """Per column the mean of the finite values (``nan`` for none), without a warning."""
    finite = np.isfinite(array)
    counts = finite.sum(axis=0)
    sums = np.where(finite, array, 0.0).sum(axis=0)
    return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def _cell(value, form):
    """``value`` formatted, a dash for nan."""
    if isinstance(value, float) and not math.isfinite(value):
        return "–"
    return form.format(value)


def _csv_value(value):
    if isinstance(value, float):
        return "" if not math.isfinite(value) else round(value, 4)
    return value


def _rules_name(rules):
    return next((f'"{name}"' for name, preset in PRESETS.items() if preset == rules), "(custom)")


def _seed_text(seeds):
    if seeds == tuple(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 2:
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))
