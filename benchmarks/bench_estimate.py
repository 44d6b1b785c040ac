"""Benchmark: marker estimation end to end, stage by stage, against a baseline or by method.

Targets per 250 k-point scan on one core of this machine: maier2011 median
<= 0.35 s (issue 10), geomark <= 1 s (issue 11), fit <= 15 s (issue 11, item
5: ``--methods geomark,fit``); peak memory <= 1 GB. The scans are the six
shipped samples
(data_samples/*.ply, 172-261 k points; subject_002 stands on its platform),
each estimated ``--repeats`` times with seeds 0, 1, ... Prints, for each scan,
the median wall time; over all runs, the median end to end and of every
stage (:attr:`geomark.pipeline.Stages.seconds`), in wall time and in CPU
time (less disturbed by other processes on a shared machine); and the peak
memory (traced Python/numpy allocations of one extra run, and the process'
maximum resident set size).

``--methods geomark,skeleton`` times several methods of this checkout the
same way, run by run in turn, and prints each one's median against the
first's. ``--baseline DIR`` times another checkout of geomark side by side, in this
one process and run by run alternately (baseline, current, current,
baseline, ...), and prints the ratio of the medians and the largest marker
difference between the two. Make the checkout with
``git worktree add /tmp/base_speed <commit>`` and remove it with
``git worktree remove /tmp/base_speed`` afterwards.

Run on one core, BLAS threads limited (set below before numpy loads, unless
already set)::

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \\
        taskset -c 0 .venv/bin/python benchmarks/bench_estimate.py \\
        [--baseline /tmp/base_speed | --methods A,B] [--repeats R] [--quick] [--scan FILE ...]
"""

from __future__ import annotations

import argparse
import os

# one core: BLAS threads must be fixed before numpy is imported
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import importlib  # noqa: E402
import importlib.util  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import geomark  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = sorted((ROOT / "data_samples").glob("*.ply"))
TARGETS = {"maier2011": 0.35, "geomark": 1.0, "fit": 15.0}


def load_baseline(root):
    """The geomark package of another checkout, imported as ``geomark_baseline``.

    geomark imports its own modules relatively, so a second copy loads beside
    the current one under another name.
    """
    init = Path(root) / "geomark" / "__init__.py"
    if not init.exists():
        raise SystemExit(f"bench_estimate: error: no geomark package in {root}")
    spec = importlib.util.spec_from_file_location(
        "geomark_baseline", init, submodule_search_locations=[str(init.parent)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules["geomark_baseline"] = module
    spec.loader.exec_module(module)
    for name in ("estimate", "io"):
        importlib.import_module(f"geomark_baseline.{name}")
    return module


def timed_run(package, scan, seed, method=None):
    """(wall s, CPU s, stage seconds, (13, 3) markers) of one estimate."""
    wall, cpu = time.perf_counter(), time.process_time()
    markers, stages = package.estimate.estimate_markers(
        scan, method=method, rng=seed, return_stages=True
    )
    return (
        time.perf_counter() - wall,
        time.process_time() - cpu,
        stages.seconds,
        markers.to_array(),
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default=None, help="a checkout of geomark to compare with")
    parser.add_argument("--repeats", type=int, default=None, help="runs per scan (default 5)")
    parser.add_argument("--quick", action="store_true", help="2 runs per scan")
    parser.add_argument("--scan", nargs="*", default=None, help="scan files instead of the samples")
    parser.add_argument("--methods", default=None, help="methods timed side by side, a,b,...")
    args = parser.parse_args(argv)
    if args.baseline and args.methods:
        parser.error("--baseline compares checkouts, --methods methods: one at a time")
    methods = args.methods.split(",") if args.methods else [None]
    repeats = args.repeats or (2 if args.quick else 5)
    paths = [Path(p) for p in args.scan] if args.scan else SAMPLES
    importlib.import_module("geomark.estimate")
    importlib.import_module("geomark.io")
    # label -> (package, method); the first label is what the others are compared with
    versions = {method or "current": (geomark, method) for method in methods}
    if args.baseline:
        versions = {"baseline": (load_baseline(args.baseline), None), **versions}
    first = next(iter(versions))
    # each package reads its own Scan (its estimate checks the class)
    scans = {name: [pkg.io.read_scan(p) for p in paths] for name, (pkg, _) in versions.items()}
    shown = scans[next(reversed(versions))]
    print(f"scans: {', '.join(f'{p.name} ({len(s):,})' for p, s in zip(paths, shown))}")
    for name, (pkg, method) in versions.items():  # warm-up: imports, caches
        pkg.estimate.estimate_markers(scans[name][0], method=method, rng=0)

    runs = {name: [] for name in versions}  # (scan index, wall, cpu, stages)
    worst = 0.0
    order = list(versions)
    for seed in range(repeats):
        for index in range(len(paths)):
            result = {}
            for name in order:
                package, method = versions[name]
                *timing, markers = timed_run(package, scans[name][index], seed, method)
                runs[name].append((index, *timing))
                result[name] = markers
            if args.baseline:
                worst = max(worst, float(np.nanmax(np.abs(result["baseline"] - result["current"]))))
            order.reverse()  # alternate who goes first

    medians = {}
    for name in versions:
        walls = [r[1] for r in runs[name]]
        cpus = [r[2] for r in runs[name]]
        medians[name] = (statistics.median(walls), statistics.median(cpus))
        per_scan = ", ".join(
            f"{p.stem} {statistics.median(r[1] for r in runs[name] if r[0] == i):.3f}"
            for i, p in enumerate(paths)
        )
        print(
            f"{name:<8s} {len(walls)} runs: wall median {medians[name][0]:.3f} s "
            f"(min {min(walls):.3f}, max {max(walls):.3f}); CPU median {medians[name][1]:.3f} s "
            f"(target median <= {TARGETS.get(name, TARGETS['maier2011'])} s)"
        )
        print(f"    per scan, wall median s: {per_scan}")
        stages = runs[name][0][3]
        print(
            "    per stage, wall median s: "
            + ", ".join(
                f"{stage} {statistics.median(r[3][stage] for r in runs[name]):.3f}"
                for stage in stages
            )
        )
    if args.baseline:
        wall_ratio = medians["baseline"][0] / medians["current"][0]
        cpu_ratio = medians["baseline"][1] / medians["current"][1]
        print(
            f"baseline / current, median: wall {wall_ratio:.2f}x, CPU {cpu_ratio:.2f}x; "
            f"largest marker difference {worst:.3g} (input units)"
        )
    for name in list(versions)[1:] if not args.baseline else ():
        print(
            f"{name} / {first}, median: wall {medians[name][0] / medians[first][0]:.2f}x, "
            f"CPU {medians[name][1] / medians[first][1]:.2f}x"
        )

    tracemalloc.start()
    package, method = versions[first]
    package.estimate.estimate_markers(scans[first][0], method=method, rng=0)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    max_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # kB on Linux
    print(
        f"peak memory ({first}): traced {traced_peak / 2**20:.0f} MiB, max RSS of this "
        f"process {max_rss / 2**20:.0f} MiB (target <= 1024 MiB)"
    )
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else "?"
    print(
        f"cores available to this process: {affinity}; OMP/OPENBLAS/MKL threads: "
        f"{os.environ['OMP_NUM_THREADS']}/{os.environ['OPENBLAS_NUM_THREADS']}/"
        f"{os.environ['MKL_NUM_THREADS']}; load average {os.getloadavg()[0]:.1f}; "
        f"numpy {np.__version__}"
    )


if __name__ == "__main__":
    main()
