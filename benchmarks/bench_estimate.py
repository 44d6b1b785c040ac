"""Benchmark: maier2011 marker estimation end to end on one 250 k-point scan.

Issue 4 target: median <= 0.5 s on one core of this machine, peak memory
<= 1 GB. The scan is data_samples/subject_002.ply (248,614 points) when present,
else the procedural body (geomark.synth.procedural) sampled at 250 k points; the
defaults and the exact alpha hull are timed side by side. Prints
min/median/max wall time over the repeats, the median of every stage, and the
peak memory: traced Python/numpy allocations of one extra run (tracemalloc)
and the process' maximum resident set size.

Run: ``.venv/bin/python benchmarks/bench_estimate.py [--quick] [--points N]
[--repeats R] [--scan FILE]``. Pin to one core with ``taskset -c 0`` (the
numbers below the table say whether BLAS threads were limited).
"""

from __future__ import annotations

import argparse
import os

# one core: BLAS threads must be fixed before numpy is imported
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import resource  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from geomark.estimate import estimate_markers  # noqa: E402
from geomark.synth.procedural import make_body  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


#: The default scan: the shipped sample closest to 250 k points (248,614 points,
#: standing on a platform in view, so preprocessing does its full work).
DEFAULT_SCAN = ROOT / "data_samples" / "subject_002.ply"

#: What is timed side by side, interleaved run by run: the estimator's
#: defaults (hull decimated at alpha / 10) and the exact alpha hull.
CONFIGS = {"default": {}, "exact hull": {"hull_decimate": None}}


def load_scan(path, n_points):
    """The scan to time: a given file, the default sample, or the test body."""
    from geomark.io import read_scan

    if path is None and DEFAULT_SCAN.exists():
        path = DEFAULT_SCAN
    if path is not None:
        scan = read_scan(path)
        return scan, f"{path} ({len(scan):,} points)"
    body = make_body(n_points, rng=0)
    return body.points, f"procedural body, {len(body.points):,} points"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 repeats instead of 11")
    parser.add_argument("--points", type=int, default=250_000)
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--scan", default=None, help="a scan file instead of the default")
    args = parser.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 11)

    scan, label = load_scan(args.scan, args.points)
    print(f"scan: {label}")
    estimate_markers(scan, rng=0)  # warm-up: imports, caches
    totals = {name: [] for name in CONFIGS}
    stages = {name: [] for name in CONFIGS}
    for run in range(repeats):
        for name, params in CONFIGS.items():
            start = time.perf_counter()
            _, st = estimate_markers(scan, rng=run, return_stages=True, **params)
            totals[name].append(time.perf_counter() - start)
            stages[name].append(st.seconds)

    for name in CONFIGS:
        t = totals[name]
        print(
            f"{name:<10s} end to end over {repeats} runs: min {min(t):.3f} s, "
            f"median {statistics.median(t):.3f} s, max {max(t):.3f} s (target median <= 0.5 s)"
        )
        print(
            "    "
            + ", ".join(
                f"{stage} {statistics.median(s[stage] for s in stages[name]):.3f}"
                for stage in stages[name][0]
            )
        )
    ratio = statistics.median(totals["exact hull"]) / statistics.median(totals["default"])
    print(f"exact hull / default, median: {ratio:.2f}x")

    tracemalloc.start()
    estimate_markers(scan, rng=0)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    max_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kB on Linux
    print(
        f"peak memory: traced {traced_peak / 2**20:.0f} MiB, "
        f"max RSS {max_rss / 2**20:.0f} MiB (target <= 1024 MiB)"
    )
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(
        f"cores available to this process: {affinity}; "
        f"OMP/OPENBLAS threads: {os.environ['OMP_NUM_THREADS']}/"
        f"{os.environ['OPENBLAS_NUM_THREADS']}; numpy {np.__version__}"
    )


if __name__ == "__main__":
    main()
