"""Batch estimation over many scans: local worker processes or a Dask cluster.

:func:`run_batch` estimates the markers of every scan it is given and writes,
into one output folder:

- ``<scan stem>.json`` per scan that succeeded: the marker JSON of
  ``geomark estimate --out`` *without* its ``seconds`` key, so that the file
  is a pure function of the scan, the settings and the scan's id — the same
  bytes whatever the engine, the number of workers, the order the scans ran
  in, or whether the run was interrupted and resumed. Written by the worker,
  atomically (temporary file, then rename).
- ``summary.csv``: one row per scan in input order — status, what the run
  measured (wall seconds, points read and used; empty for a scan skipped by
  ``resume``), the 13 markers, the 12 features and the flags; the same
  table as ``summary.parquet`` when pyarrow is installed (the dask extra
  brings it).
- ``errors.csv``: ``scan, reason`` (one line) for each scan that failed; the
  run goes on past them.
- ``.geomark-batch.json``: the settings, so that ``resume=True`` refuses to
  mix results of different settings.

Each scan's seed is derived from its stem and the batch seed
(:func:`scan_seed`), never from its position or its worker. Scans are read by
the workers: the client holds paths and small result rows only, and streams
rows to disk as they arrive. With a Dask cluster (``scheduler="tcp://..."``)
the workers must see the inputs and the output folder at the same paths
(a shared file system). A cluster is started with::

    dask scheduler                      # prints tcp://HOST:8786
    dask worker tcp://HOST:8786 --nworkers 4 --nthreads 1

Faults: a scan whose worker process dies is retried (``retries`` times) and
then reported; a scan that runs longer than ``timeout`` seconds is cut off
and reported (in a process pool by an alarm in the worker; on Dask, where a
scan runs in a worker thread, by restarting its worker, timed from when the
client first sees it running, to about a second).

Memory: a worker needs about 0.3 GB for a 250 k-point scan; a 5 M-point
scan peaked at 2.1 GB, so scans above :data:`MAX_POINTS` are voxel-thinned
first (one point per voxel of :data:`THIN_VOXEL` of the scan's extent,
~200 k points left): 0.5 GB, and on a 5 M-point procedural body the markers
moved by at most 0.5 mm. ``points`` and ``points_used`` in the summary say
when it happened.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import glob
import hashlib
import io as _io
import json
import math
import os
import signal
import threading
import time
from collections import deque
from pathlib import Path

from ._parallel import progress_callback
from .errors import GeomarkError, InputError
from .estimate import DEFAULT_METHOD
from .features import FEATURE_NAMES
from .markers import MARKER_NAMES, MarkerSet

#: Suffixes a folder given as input is searched for (text columns .csv/.txt are
#: left out: survey folders hold manifests and notes under those names; name
#: such scans explicitly or by a glob).
FOLDER_SUFFIXES = (".ply", ".pcd", ".xyz", ".pts", ".asc", ".npy", ".npz", ".obj", ".off", ".stl")
#: Columns of ``summary.csv``, in order.
SUMMARY_COLUMNS = (
    ("scan", "subject", "gender", "site", "status", "seconds", "points", "points_used", "units")
    + tuple(f"{name}_{axis}" for name in MARKER_NAMES for axis in "xyz")
    + FEATURE_NAMES
    + tuple(f"flags_{name}" for name in MARKER_NAMES)
)
SETTINGS_FILE = ".geomark-batch.json"
#: The scheduler's HTTP server (health, metrics; on even without the dashboard) on
#: any free loopback port, never the shared default 8787.
LOOPBACK_HTTP = {"dashboard_address": "127.0.0.1:0"}
#: Formats written beside the marker JSON on request (:mod:`geomark.export`).
EXTRA_FORMATS = ("c3d", "trc")
#: Scans with more points than this are voxel-thinned before the pipeline, to
#: bound a worker's memory (a 5 M-point scan peaks at 2.1 GB unthinned).
MAX_POINTS = 1_000_000
#: The thinning voxel's edge, as a fraction of the scan's largest extent:
#: 3.4 mm for a 1.7 m body, leaving ~200 k points, as many as a usual scan holds.
THIN_VOXEL = 1 / 500


@dataclasses.dataclass(frozen=True)
class ScanJob:
    """One scan of a batch: its ``path``, its ``stem`` (id, output name and seed) and
    what a manifest said of it (``subject``, ``gender``, ``site``; empty when not given)."""

    path: str
    stem: str
    subject: str = ""
    gender: str = ""
    site: str = ""


@dataclasses.dataclass(frozen=True)
class BatchSettings:
    """What every scan of a batch is estimated with (sent to the workers).

    ``estimate`` is a picklable function ``(scan, *, method, rng, n_runs) ->
    MarkerSet``; None means :func:`geomark.estimate_markers`.
    """

    out: str
    method: str = DEFAULT_METHOD
    runs: int = 1
    seed: int = 0
    timeout: float | None = None
    estimate: object = None
    max_points: int | None = MAX_POINTS
    formats: tuple = ()

    def fingerprint(self):
        """The settings a resumed run must share with the first run."""
        return {
            "method": self.method,
            "runs": self.runs,
            "seed": self.seed,
            "max_points": self.max_points,
        }


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """Counts of a finished batch and where its tables are."""

    total: int
    done: int
    skipped: int
    failed: int
    seconds: float
    summary: Path
    errors: Path

    @property
    def scans_per_second(self):
        """Scans estimated (not skipped) per wall second."""
        return self.done / self.seconds if self.seconds > 0 else 0.0


def run_batch(
    inputs,
    out,
    *,
    method=DEFAULT_METHOD,
    workers=None,
    scheduler=None,
    resume=False,
    runs=1,
    seed=0,
    timeout=None,
    retries=2,
    max_points=MAX_POINTS,
    formats=(),
    progress=None,
    estimate=None,
):
    """Estimate the markers of many scans, in parallel; see the module notes.

    Parameters
    ----------
    inputs : sequence of str or Path
        Scan files, folders (their scans, not recursively), globs, or manifest
        CSV files (a header whose first column is ``path``; optional columns
        ``subject``, ``gender``, ``site``; relative paths from the manifest's folder).
    out : str or Path
        Output folder (created).
    method : str
        A key of :data:`geomark.estimate.METHODS`.
    workers : int, optional
        Worker processes (default: the CPU count); with a running Dask
        cluster, the cluster's own workers are used.
    scheduler : None, "local" or str
        None: a local process pool; ``"local"``: a Dask LocalCluster on
        127.0.0.1; ``"tcp://host:port"``: an existing Dask scheduler.
    resume : bool
        Skip scans whose marker JSON already exists and is valid.
    runs : int
        Monte-Carlo runs per scan (``n_runs`` of the method).
    seed : int
        Batch seed; each scan's seed is :func:`scan_seed` of its stem.
    timeout : float, optional
        Seconds after which a scan is cut off and reported.
    retries : int
        Times a scan is run again after its worker process died.
    max_points : int or None
        Scans with more points are voxel-thinned first (:data:`THIN_VOXEL`)
        so that a worker stays well under 1 GB; None never thins.
    formats : sequence of str
        Further files per scan beside its marker JSON: ``"c3d"``, ``"trc"``
        (see :mod:`geomark.export`).
    progress : callable, bool or None
        A callable is called with a dict per scan (``scan``, ``status`` —
        done, skipped or failed —, ``seconds``, ``reason``, ``count``,
        ``total``); ``True``: a bar on stderr with rate and ETA (tqdm's, or a
        counter line); ``None`` (default): a bar when stderr is a terminal;
        ``False``: nothing.
    estimate : callable, optional
        See :class:`BatchSettings`.

    Returns
    -------
    BatchResult
    """
    from .estimate import METHODS

    if method not in METHODS:
        raise InputError(f"expected method one of {', '.join(METHODS)}, got {method!r}")
    for name, value, low in (("runs", runs, 1), ("seed", seed, 0), ("retries", retries, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise InputError(f"expected {name} as an integer >= {low}, got {value!r}")
    if max_points is not None and (
        isinstance(max_points, bool) or not isinstance(max_points, int) or max_points < 1
    ):
        raise InputError(f"expected max_points as a positive integer or None, got {max_points!r}")
    if timeout is not None and (
        isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not timeout > 0
    ):
        raise InputError(f"expected timeout as a positive number of seconds, got {timeout!r}")
    workers = _workers(workers)
    jobs = collect_scans(inputs)
    out = _output_folder(out)
    settings = BatchSettings(
        str(out), method, runs, seed, timeout, estimate, max_points, _formats(formats)
    )
    _check_settings(out, settings, resume)
    start = time.perf_counter()
    counts = {"done": 0, "skipped": 0, "failed": 0}

    def record(job, result):
        counts[result["status"]] += 1
        tables.add(job.stem, result)
        event = {k: result.get(k) for k in ("status", "seconds", "reason")}
        event = {"scan": job.stem, **event, "count": sum(counts.values()), "total": len(jobs)}
        if callable(progress):
            progress(event)
        elif on_done is not None:
            on_done(event["count"], event["total"])

    shown = False if callable(progress) else progress  # a callable gets the events, not a bar
    with progress_callback(shown, total=len(jobs), unit="scan", desc="batch") as on_done:
        tables = _Tables(out)
        try:
            todo = []
            for job in jobs:
                kept = _existing_result(job, settings) if resume else None
                if kept is None:
                    todo.append(job)
                else:
                    record(job, {"status": "skipped", "row": _row(job, "skipped", None, kept)})
            engine = _process_pool if scheduler is None else _dask
            engine(todo, settings, workers, scheduler, retries, record)
            summary, errors = tables.finish([job.stem for job in jobs])
        finally:
            tables.close()
    return BatchResult(
        len(jobs),
        counts["done"],
        counts["skipped"],
        counts["failed"],
        time.perf_counter() - start,
        summary,
        errors,
    )


def collect_scans(inputs):
    """The :class:`ScanJob` list of files, folders, globs and manifests, in order.

    Raises
    ------
    InputError
        No input, an input that is neither a file, a folder nor a matching
        glob, or two scans with the same stem (they would write the same
        marker file).
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    jobs, stems, files = [], {}, set()
    for given in inputs:
        for job in _expand(os.fspath(given)):
            key = os.path.realpath(job.path)
            if key in files:
                continue  # named twice (a file and its folder): estimated once
            if job.stem in stems:
                raise InputError(
                    f"expected scans with distinct names, got {stems[job.stem]} and {job.path} "
                    f"both writing {job.stem}.json"
                )
            stems[job.stem] = job.path
            files.add(key)
            jobs.append(job)
    if not jobs:
        raise InputError(f"expected at least one scan, got none in {list(map(str, inputs))}")
    return jobs


def scan_seed(stem, seed=0):
    """The seed of one scan: a stable hash of the batch seed and the scan's stem.

    >>> scan_seed("subject_000") == scan_seed("subject_000")
    True
    >>> scan_seed("subject_000") != scan_seed("subject_000", seed=1)
    True
    """
    digest = hashlib.sha256(f"{seed}/{stem}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def run_scan(job, settings):
    """Estimate one scan in a worker: read it, estimate, write its marker JSON.

    Returns a small dict (``status`` done or failed, ``seconds``, ``reason``,
    ``row`` for the summary); errors of the scan are returned, not raised.
    """
    start = time.perf_counter()
    try:
        with _limited_threads(), _deadline(settings.timeout):
            markers, counts = _estimate(job, settings)
            _write_results(Path(settings.out), job.stem, markers, settings.formats)
    except GeomarkError as exc:
        return _failure(job, str(exc), start)
    except _Timeout:
        return _failure(job, f"timed out after {settings.timeout:g} s", start)
    except Exception as exc:  # a bug on one scan must not stop the batch: report it
        return _failure(job, f"internal error: {type(exc).__name__}: {exc}", start)
    seconds = time.perf_counter() - start
    row = _row(job, "done", seconds, markers, counts)
    return {"status": "done", "seconds": seconds, "row": row}


# --- engines -------------------------------------------------------------------


def _process_pool(jobs, settings, workers, scheduler, retries, record):
    """Run ``jobs`` on a spawned process pool, at most ``workers`` in flight.

    A worker that dies breaks the whole pool: every scan then in flight is
    counted one attempt and queued again, and a new pool is started.
    """
    import concurrent.futures as cf
    import multiprocessing

    pending = deque((job, 0) for job in jobs)
    context = multiprocessing.get_context("spawn")
    while pending:
        with cf.ProcessPoolExecutor(workers, mp_context=context) as pool:
            inflight, broken = {}, False
            while (pending or inflight) and not broken:
                while pending and len(inflight) < workers:
                    job, attempts = pending.popleft()
                    inflight[pool.submit(run_scan, job, settings)] = (job, attempts)
                done, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
                for future in done:
                    job, attempts = inflight.pop(future)
                    try:
                        record(job, future.result())
                    except cf.process.BrokenProcessPool:
                        broken = True
                        _retry(job, attempts, retries, pending, record)
            for future, (job, attempts) in inflight.items():  # the pool is broken
                if future.done() and future.exception() is None:
                    record(job, future.result())  # finished before the break
                else:
                    _retry(job, attempts, retries, pending, record)


def _dask(jobs, settings, workers, scheduler, retries, record):
    """Run ``jobs`` on a Dask cluster (a new LocalCluster or ``scheduler``'s)."""
    from .errors import require

    require("distributed", "dask")
    import dask
    from distributed import Client, LocalCluster, wait

    with contextlib.ExitStack() as stack:
        # a LocalCluster's workers take this configuration: the sampling profiler
        # (for the dashboard, which is off) would take CPU from the scans, and
        # a new or restarted worker imports the pipeline before its first scan
        # (so that the import does not count in that scan's timeout)
        config = {
            "distributed.scheduler.allowed-failures": retries,
            "distributed.worker.profile.enabled": False,
            "distributed.worker.preload": ["geomark.estimate", "geomark.io"],
        }
        stack.enter_context(dask.config.set(config))
        if scheduler == "local":
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    scheduler_kwargs=LOOPBACK_HTTP,
                )
            )
            client = stack.enter_context(Client(cluster))
        else:
            if not str(scheduler).startswith(("tcp://", "tls://", "inproc://")):
                raise InputError(
                    f"expected scheduler 'local' or tcp://HOST:PORT, got {scheduler!r}"
                )
            try:
                client = stack.enter_context(Client(scheduler, timeout=10))
            except OSError as exc:
                raise InputError(f"expected a Dask scheduler at {scheduler}, got: {exc}") from None
            threads = [w["nthreads"] for w in client.scheduler_info()["workers"].values()]
            workers = max(1, sum(threads))
        pending = deque(jobs)
        inflight = {}  # future -> (job, when first seen running)
        while pending or inflight:
            # one scan per worker thread: a scan handed to a worker runs at once,
            # so its timeout starts then
            while pending and len(inflight) < workers:
                job = pending.popleft()
                key = f"geomark-{job.stem}-{hashlib.sha1(job.path.encode()).hexdigest()[:8]}"
                future = client.submit(run_scan, job, settings, key=key, pure=False)
                inflight[future] = (job, None)
            try:  # wake up every second to look for hung scans
                done, _ = wait(list(inflight), timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = ()
            for future in done:
                job, _ = inflight.pop(future)
                if future.status == "finished":
                    record(job, future.result())
                else:
                    reason = f"its worker failed {retries + 1} times ({future.exception()})"
                    record(job, _failure(job, " ".join(reason.split()), None))
            if settings.timeout is not None:
                _cut_off_hung(client, inflight, settings.timeout, record)


def _cut_off_hung(client, inflight, timeout, record):
    """Report and stop the Dask tasks that have run longer than ``timeout``.

    A task runs in a worker thread, which cannot be stopped: its worker
    process is restarted instead.
    """
    now = time.monotonic()
    running = {key for keys in client.processing().values() for key in keys}
    hung = []
    for future, (job, started) in list(inflight.items()):
        if started is None and future.key in running:
            inflight[future] = (job, now)
        elif started is not None and now - started > timeout:
            hung.append(future)
    if not hung:
        return
    where = {key: worker for worker, keys in client.processing().items() for key in keys}
    for future in hung:
        job, started = inflight.pop(future)
        record(job, _failure(job, f"timed out after {timeout:g} s", None))
        future.cancel()
    stuck = sorted({where[f.key] for f in hung if f.key in where})
    if stuck:
        client.restart_workers(stuck)


def _retry(job, attempts, retries, pending, record):
    if attempts < retries:
        pending.appendleft((job, attempts + 1))
    else:
        record(job, _failure(job, f"its worker process died {attempts + 1} times", None))


# --- what a worker does ----------------------------------------------------------


def _estimate(job, settings):
    """The markers of one scan, and the points read and used."""
    from .io import read_scan

    scan = read_scan(job.path)
    read = len(scan)
    if settings.max_points is not None and read > settings.max_points:
        scan = _thinned(scan)
    from .estimate import METHODS, estimate_markers

    estimate = settings.estimate or estimate_markers
    # a method without segmenter runs (geomark, golden) takes no n_runs: one
    # run is its own; asked for more, it says so
    takes_runs = "n_runs" in METHODS[settings.method].estimator._get_param_names()
    runs = {"n_runs": settings.runs} if takes_runs or settings.runs != 1 else {}
    rng = scan_seed(job.stem, settings.seed)
    markers = estimate(scan, method=settings.method, rng=rng, **runs)
    return markers, (read, len(scan))


def _thinned(scan):
    """``scan`` with one point per voxel of :data:`THIN_VOXEL` of its largest extent."""
    import numpy as np

    from .io import Scan
    from .preprocess import voxel_downsample_mask

    points = scan.points
    keep = voxel_downsample_mask(points, float(np.ptp(points, axis=0).max()) * THIN_VOXEL)
    metadata = {**scan.metadata, "thinned_from": len(points)}
    return Scan(points[keep], name=scan.name, units=scan.units, metadata=metadata)


def _write_results(out, stem, markers, formats):
    """The marker JSON, after the other formats: a JSON present means all are there."""
    from .export import write_marker_file
    from .io import _write_atomic

    for suffix in formats:
        write_marker_file(out / f"{stem}.{suffix}", markers)
    data = markers.to_dict()
    del data["seconds"]  # wall time goes to the summary: the file stays reproducible
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"
    _write_atomic(out / f"{stem}.json", lambda f: f.write(text.encode("utf-8")), what="marker file")


class _Timeout(Exception):
    """Raised in a worker's main thread when a scan outlasts its timeout."""


@contextlib.contextmanager
def _deadline(seconds):
    """Interrupt the block after ``seconds`` (SIGALRM; main thread of a process only).

    Dask runs tasks in worker threads: there the client cuts hung tasks off.
    """
    if seconds is None or threading.current_thread() is not threading.main_thread():
        yield
        return

    def expire(signum, frame):
        raise _Timeout

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


_THREADS_LIMITED = []


@contextlib.contextmanager
def _limited_threads():
    # one BLAS/OpenMP thread per worker: N workers on N cores, not N × N threads
    if not _THREADS_LIMITED:
        from threadpoolctl import threadpool_limits

        _THREADS_LIMITED.append(threadpool_limits(1))
    yield


def _failure(job, reason, start):
    seconds = None if start is None else time.perf_counter() - start
    return {
        "status": "failed",
        "seconds": seconds,
        "reason": " ".join(reason.split()),
        "row": _row(job, "failed", seconds, None),
    }


def _row(job, status, seconds, markers, counts=("", "")):
    """The summary row of one scan, as strings (floats written to round-trip)."""
    from .features import segment_features

    row = [job.stem, job.subject, job.gender, job.site, status]
    row += ["" if seconds is None else f"{seconds:.3f}", *counts]
    if markers is None:
        return row + [""] * (len(SUMMARY_COLUMNS) - len(row))
    row.append(markers.units)
    row += [_number(v) for v in markers.to_array().ravel()]
    try:
        features = segment_features([markers])[0]
    except GeomarkError:
        features = [math.nan] * len(FEATURE_NAMES)
    row += [_number(v) for v in features]
    row += [";".join(markers.flags[name]) for name in MARKER_NAMES]
    return row


def _number(value):
    value = float(value)
    return repr(value) if math.isfinite(value) else ""


# --- inputs, outputs, resume ----------------------------------------------------------


def _expand(given):
    path = Path(given)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in FOLDER_SUFFIXES)
        return [ScanJob(str(p), p.stem) for p in files if p.is_file()]
    if path.is_file():
        if path.suffix.lower() == ".csv" and _is_manifest(path):
            return _read_manifest(path)
        return [ScanJob(str(path), path.stem)]
    if glob.has_magic(given):
        matches = sorted(glob.glob(given, recursive=True))
        if not matches:
            raise InputError(f"expected scans matching {given!r}, got no match")
        return [ScanJob(m, Path(m).stem) for m in matches if Path(m).is_file()]
    raise InputError(f"expected a scan file, folder, glob or manifest, got no such path: {given}")


def _is_manifest(path):
    with open(path, encoding="utf-8-sig", errors="replace") as f:
        first = f.readline()
    return first.split(",")[0].strip().strip('"').lower() == "path"


def _read_manifest(path):
    with open(path, encoding="utf-8-sig", newline="") as f:
        rows = list(csv.DictReader(f))
    jobs = []
    for number, row in enumerate(rows, start=2):
        scan = (row.get("path") or "").strip()
        if not scan:
            raise InputError(
                f"expected a scan path in every row of {path}, got none on line {number}"
            )
        scan = Path(scan) if Path(scan).is_absolute() else path.parent / scan
        fields = {k: (row.get(k) or "").strip() for k in ("subject", "gender", "site")}
        jobs.append(ScanJob(str(scan), scan.stem, **fields))
    return jobs


def _output_folder(out):
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"expected --out as a folder, got an existing file: {out}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        reason = exc.strerror or exc
        raise InputError(f"expected to create the folder {out}, got {reason}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise InputError(f"expected a writable folder for --out, got read-only: {out}")
    return out


def _check_settings(out, settings, resume):
    """Record the settings of a new run; on resume, insist they are the first run's."""
    from .io import _write_atomic

    path = out / SETTINGS_FILE
    wanted = settings.fingerprint()
    if resume and path.exists():
        try:
            found = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            found = None
        if found != wanted:
            raise InputError(
                f"expected to resume with the settings of the first run {found}, got {wanted}: "
                "use another --out folder for other settings"
            )
        return
    text = json.dumps(wanted, sort_keys=True) + "\n"
    _write_atomic(path, lambda f: f.write(text.encode()), what="batch settings file")


def _existing_result(job, settings):
    """The MarkerSet of a valid marker JSON already written for ``job``, else None."""
    path = Path(settings.out) / f"{job.stem}.json"
    if not path.is_file():
        return None
    try:
        markers = MarkerSet.from_json(path.read_text(encoding="utf-8"))
    except (GeomarkError, OSError, ValueError, TypeError):
        return None  # damaged: estimate again
    if markers.method != settings.method or markers.scan != Path(job.path).name:
        return None
    if not all(path.with_suffix(f".{suffix}").is_file() for suffix in settings.formats):
        return None
    return markers


def _formats(formats):
    formats = tuple(dict.fromkeys(str(f).lower().lstrip(".") for f in formats))
    unknown = [f for f in formats if f not in EXTRA_FORMATS + ("json",)]
    if unknown:
        raise InputError(f"expected formats from json, {', '.join(EXTRA_FORMATS)}, got {unknown}")
    if "c3d" in formats:
        from .errors import require

        require("ezc3d", "export")  # before any work, not once per scan
    return tuple(f for f in formats if f != "json")


def _workers(workers):
    if workers is None:
        return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"expected workers as a positive integer, got {workers!r}")
    return workers


class _Tables:
    """``summary.csv`` and ``errors.csv``, streamed as results arrive.

    Rows go to hidden journal files as they come (only their offsets are
    kept), and are copied in input order into the final tables at the end.
    """

    def __init__(self, out):
        self.out = out
        self.journals = {}
        self.offsets = {"summary": {}, "errors": {}}
        for name in self.offsets:
            self.journals[name] = open(out / f".{name}.journal.csv", "w+b")  # noqa: SIM115

    def add(self, stem, result):
        self._append("summary", stem, result["row"])
        if result["status"] == "failed":
            self._append("errors", stem, [stem, result["reason"]])

    def finish(self, order):
        from .io import _write_atomic

        paths = []
        headers = {"summary": list(SUMMARY_COLUMNS), "errors": ["scan", "reason"]}
        for name, journal in self.journals.items():
            journal.flush()
            offsets = self.offsets[name]

            def write(f, journal=journal, offsets=offsets, header=headers[name]):
                f.write(_csv_line(header))
                for stem in order:
                    if stem in offsets:
                        journal.seek(offsets[stem])
                        f.write(journal.readline())

            paths.append(_write_atomic(self.out / f"{name}.csv", write, what=f"{name} table"))
        _parquet(paths[0])
        return tuple(paths)

    def close(self):
        for journal in self.journals.values():
            journal.close()
            with contextlib.suppress(OSError):
                os.unlink(journal.name)

    def _append(self, name, stem, row):
        journal = self.journals[name]
        journal.seek(0, os.SEEK_END)
        self.offsets[name][stem] = journal.tell()
        journal.write(_csv_line(row))


def _parquet(csv_path):
    """``summary.parquet`` beside ``summary.csv``, the same table, when pyarrow is there."""
    from .io import _write_atomic

    try:
        from pyarrow import csv as pa_csv
        from pyarrow import parquet
    except ImportError:
        return None
    # every flag and name column stays text, even when all its cells are empty
    text = {name: "string" for name in SUMMARY_COLUMNS if not _numeric_column(name)}
    options = pa_csv.ConvertOptions(column_types=text, strings_can_be_null=False)
    table = pa_csv.read_csv(csv_path, convert_options=options)
    target = csv_path.with_suffix(".parquet")
    return _write_atomic(target, lambda f: parquet.write_table(table, f), what="summary table")


def _numeric_column(name):
    return (
        name in ("seconds", "points", "points_used")
        or name[-2:] in ("_x", "_y", "_z")
        or (name in FEATURE_NAMES)
    )


def _csv_line(row):
    text = _io.StringIO()
    csv.writer(text, lineterminator="\n").writerow(row)
    return text.getvalue().encode("utf-8")
