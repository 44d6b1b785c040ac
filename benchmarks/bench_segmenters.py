"""Benchmark: every segmenter of geomark.cluster.SEGMENTERS on a 250 k-point projected scan.

Each segmenter runs with its defaults (LLE and Litinskii-Romanov on the random
sample their defaults draw), and Litinskii-Romanov also on 50 k points with no
sampling at all (target: at most 10 s on one core), at thresholds that keep
the link count in memory (the cost grows as ``N^2 T^2``).

Run: ``.venv/bin/python benchmarks/bench_segmenters.py [--quick] [--scan PLY]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

import geomark as gm
from geomark import pipeline
from geomark.cluster import SEGMENTERS, LitinskiiRomanov

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_hull import timed  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def projected_scan(path, n, *, rng=0):
    """(n, 2) projected points of the scan at ``path``, drawn at random (all if fewer)."""
    prepared = pipeline.preprocess(gm.read_scan(path), rng=rng)
    points2d = pipeline.project(prepared).points2d
    pick = np.random.default_rng(rng).permutation(len(points2d))[:n]
    return points2d[np.sort(pick)]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--scan", default=str(ROOT / "data_samples" / "subject_004.ply"))
    parser.add_argument("--points", type=int, default=250_000, help="points of the scan used")
    parser.add_argument("--repeats", type=int, default=None, help="runs per measurement")
    args = parser.parse_args(argv)
    repeats = args.repeats or (3 if args.quick else 7)

    points = projected_scan(args.scan, args.points)
    print(f"{Path(args.scan).name}: {len(points)} projected points, {repeats} runs each")
    print(f"{'segmenter':<34} {'median s':>9} {'min s':>7} {'clusters':>9}")
    for name, factory in SEGMENTERS.items():
        times, fitted = timed(lambda f=factory: f(random_state=0).fit(points), repeats)
        centres = getattr(fitted, "cluster_centers_", getattr(fitted, "nodes_", None))
        print(f"{name:<34} {statistics.median(times):9.3f} {min(times):7.3f} {len(centres):9d}")

    sample = points[np.random.default_rng(1).permutation(len(points))[:50_000]]
    for threshold in (0.01, 0.02):
        lr = LitinskiiRomanov(threshold=threshold, max_samples=None, random_state=0)
        times, fitted = timed(lambda lr=lr: lr.fit(sample), repeats)
        label = f"lr, 50 k points, T={threshold}"
        print(
            f"{label:<34} {statistics.median(times):9.3f} {min(times):7.3f} "
            f"{len(fitted.cluster_centers_):9d}"
        )


if __name__ == "__main__":
    main()
