"""Seconds per subject of the chapter-4 experiment, the old way and today's, side by side.

For every subject of a folder (``geomark synth --n 20 --out DIR --seed 5``
makes one) and every method, one process, one core:

- *before*: what ``experiment._one`` did until the Monte Carlo shared its
  stages: the method's estimate, two whole seeded runs to tell whether the
  method reads its seed, then the rest of the ``--runs`` whole runs (seeded,
  or on resampled points for a seed-blind method); a run is one segmenter
  run (``n_runs=1``), as it is now;
- *after*: ``run_experiment`` itself, into a fresh folder.

It prints the median and mean seconds per subject of each, the speed-up,
and what 600 subjects × 10 runs would take on two worker processes
(half the one-process time: subjects are independent).

    .venv/bin/python benchmarks/bench_experiment.py DIR [--runs 10] [--subjects 20]
        [--methods skeleton,maier2011]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

import numpy as np

from geomark.estimate import METHODS, estimate_markers
from geomark.experiment import find_subjects, run_experiment, subject_seed
from geomark.io import Scan, read_scan

#: The issue's experiment: subjects, Monte-Carlo runs, worker processes, minutes allowed.
TARGET_SUBJECTS, TARGET_RUNS, TARGET_WORKERS, TARGET_MINUTES = 600, 10, 2, 30


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", help="subjects with truth (find_subjects)")
    parser.add_argument("--runs", type=int, default=TARGET_RUNS)
    parser.add_argument("--subjects", type=int, default=20, help="at most this many")
    parser.add_argument("--methods", default="skeleton,maier2011")
    args = parser.parse_args()
    subjects = find_subjects(args.folder)[: args.subjects]
    print(f"{len(subjects)} subjects, {args.runs} runs, one process; load {os.getloadavg()[0]:.1f}")
    for method in args.methods.split(","):
        before = [_before(s, method, args.runs) for s in subjects]
        after = _after(subjects, method, args.runs)
        for label, seconds in (("before", before), ("after", after)):
            hours = TARGET_SUBJECTS * np.mean(seconds) * TARGET_RUNS / args.runs / TARGET_WORKERS
            print(
                f"{method:<17} {label:<6} median {statistics.median(seconds):5.2f} s, "
                f"mean {np.mean(seconds):5.2f} s per subject; {TARGET_SUBJECTS} × "
                f"{TARGET_RUNS} on {TARGET_WORKERS} workers: {hours / 60:5.1f} min "
                f"(target {TARGET_MINUTES})"
            )
        print(f"{method:<17} speed-up {np.mean(before) / np.mean(after):.1f}×")


def _before(subject, method, runs):
    """Seconds of one subject the old way: 1 + 2 + (runs − 2) or 1 + 2 + runs whole estimates."""
    start = time.perf_counter()
    scan = read_scan(subject.scan)
    seed = subject_seed(subject.name)
    estimate_markers(scan, method=method, rng=seed)
    one = {"n_runs": 1} if "n_runs" in METHODS[method].estimator._get_param_names() else {}
    seeds = np.random.default_rng(seed).integers(0, 2**31 - 1, size=2 * runs)
    trial = [estimate_markers(scan, method=method, rng=int(s), **one) for s in seeds[:2]]
    if np.array_equal(*(t.to_array() for t in trial)):
        points = scan.points
        for resample in seeds[runs:]:
            draw = np.random.default_rng(int(resample)).integers(0, len(points), len(points))
            resampled = Scan(points[draw], name=scan.name, units=scan.units)
            estimate_markers(resampled, method=method, rng=int(seeds[0]), **one)
    else:
        for s in seeds[2:runs]:
            estimate_markers(scan, method=method, rng=int(s), **one)
    return time.perf_counter() - start


def _after(subjects, method, runs):
    """Seconds per subject of run_experiment (one process), subject by subject."""
    seconds, last = [], [time.perf_counter()]

    def lap(done, total):
        now = time.perf_counter()
        seconds.append(now - last[0])
        last[0] = now

    with tempfile.TemporaryDirectory(prefix="geomark-bench-experiment-") as out:
        run_experiment(subjects, out, methods=(method,), runs=runs, progress=lap)
    return seconds


if __name__ == "__main__":
    main()
