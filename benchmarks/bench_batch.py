"""Throughput of geomark.batch: local process pool and Dask LocalCluster, 1 and 2 workers.

Makes ``--n`` procedural bodies of ``--points`` points (PLY, in a temporary
folder), then runs the same batch four times — process pool and Dask
LocalCluster, each with 1 and 2 workers — into fresh output folders, and
prints for each the wall time (start-up of the workers included), scans/s,
the median seconds per scan measured inside the workers, the 2-worker
speed-up, and Dask's overhead per scan against the process pool. Every run
must give byte-identical marker files; the script checks it.

    .venv/bin/python benchmarks/bench_batch.py [--n 40] [--points 250000]

The issue's target set is 200 scans; the default here is smaller to keep
``make bench`` short on a shared 2-core machine (pass ``--n 200`` for it).
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import tempfile
import time
from pathlib import Path

from geomark.batch import run_batch
from geomark.io import write_ply
from geomark.synth.procedural import make_body


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=40, help="scans (default 40)")
    parser.add_argument("--points", type=int, default=250_000, help="points per scan")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="geomark-bench-batch-") as tmp:
        tmp = Path(tmp)
        scans = tmp / "scans"
        scans.mkdir()
        for i in range(args.n):
            write_ply(scans / f"body_{i:04d}.ply", make_body(args.points, rng=i).points)
        print(f"{args.n} procedural scans of {args.points:,} points; load {os.getloadavg()[0]:.1f}")
        rows, outputs = {}, {}
        for engine, scheduler in (("process pool", None), ("dask LocalCluster", "local")):
            for workers in (1, 2):
                out = tmp / f"{engine.split()[0]}-{workers}"
                start = time.perf_counter()
                result = run_batch([scans], out, workers=workers, scheduler=scheduler)
                wall = time.perf_counter() - start
                assert result.done == args.n, result
                per_scan = statistics.median(_seconds(out))
                rows[engine, workers] = wall
                outputs[engine, workers] = {p.name: p.read_bytes() for p in out.glob("body_*")}
                print(
                    f"{engine:<18} {workers} worker(s): {wall:6.1f} s, "
                    f"{args.n / wall:5.2f} scans/s, median {per_scan:.2f} s per scan in a worker"
                )
        first = next(iter(outputs.values()))
        assert all(files == first for files in outputs.values()), "marker files differ"
        print("marker files byte-identical across the four runs")
        for engine in ("process pool", "dask LocalCluster"):
            print(f"{engine}: 2-worker speed-up {rows[engine, 1] / rows[engine, 2]:.2f}x")
        for workers in (1, 2):
            pool, dask = rows["process pool", workers], rows["dask LocalCluster", workers]
            print(
                f"dask overhead, {workers} worker(s): {(dask - pool) / args.n * 1000:+.0f} ms "
                f"per scan ({(dask - pool) / pool * 100:+.1f} % of the process pool's time)"
            )


def _seconds(out):
    with open(out / "summary.csv", newline="") as f:
        return [float(row["seconds"]) for row in csv.DictReader(f)]


if __name__ == "__main__":
    main()
