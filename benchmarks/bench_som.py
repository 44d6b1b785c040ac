"""Benchmark: the vectorised 1-D SOM on a 250 k-point body silhouette.

Target (helper brief for issue 4): ``som_1d`` with 22 nodes on 250 k points in
well under 0.2 s.  Also times the ``SOM1D`` estimator (which adds input
validation and both error measures) and, for scale, a small thesis Fig. 50
node-count sweep.

Run: ``.venv/bin/python benchmarks/bench_som.py [--quick] [--points N]``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from geomark.cluster import SOM1D, node_count_sweep, som_1d

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_hull import body_silhouette, summary, timed  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, no sweep")
    parser.add_argument("--points", type=int, default=250_000, help="number of points")
    parser.add_argument("--nodes", type=int, default=22, help="SOM nodes (thesis: 22)")
    parser.add_argument("--repeats", type=int, default=None, help="runs per measurement")
    args = parser.parse_args(argv)
    repeats = args.repeats or (5 if args.quick else 15)

    points = body_silhouette(args.points, rng=0)
    print(f"{args.points} points, {args.nodes} nodes")
    som_times, (nodes, labels) = timed(lambda: som_1d(points, n_nodes=args.nodes, rng=0), repeats)
    print(summary("som_1d", som_times) + "   (target median << 0.2 s)")
    fit_times, som = timed(lambda: SOM1D(n_nodes=args.nodes, random_state=0).fit(points), repeats)
    print(summary("SOM1D.fit (+ QE and TE)", fit_times))
    print(
        f"quantisation error {som.quantization_error_:.4f}   "
        f"topographic error {som.topographic_error_:.4f}"
    )
    if not args.quick:
        counts = [10, 16, 22, 28, 34]
        start = time.perf_counter()
        sweep = node_count_sweep(points[:50_000], counts, n_runs=10, rng=0)
        print(
            f"node_count_sweep, 50 k points, {len(counts)} counts x 10 runs: "
            f"{time.perf_counter() - start:.2f} s"
        )
        for k, qe, qs, te, ts in zip(
            sweep["n_nodes"],
            sweep["qe_mean"],
            sweep["qe_std"],
            sweep["te_mean"],
            sweep["te_std"],
            strict=True,
        ):
            print(f"  {k:3d} nodes  QE {qe:.4f} +- {qs:.4f}   TE {te:.4f} +- {ts:.4f}")
    print(f"median som_1d {statistics.median(som_times) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
