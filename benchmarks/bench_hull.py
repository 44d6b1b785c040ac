"""Benchmark: geomark's alpha hull against alphashape on a 250 k-point silhouette.

Issue 4 target: ``alpha_hull`` at least 20x faster than ``alphashape.alphashape``
on the same projected points and the same alpha, with the same polygon (area
and symmetric difference within 1 %), both measured in this one run.

The points are a body-like coronal silhouette in the thesis' normalised space
(column 0 = height, 0 at the feet, ~1 at the top of the head; column 1 =
lateral): legs apart, arms abducted, torso, neck and head, sampled uniformly.

Run: ``.venv/bin/python benchmarks/bench_hull.py [--quick] [--points N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from geomark.shape import alpha_hull, alpha_hull_reference

#: Body parts as capsules (segment end 1, segment end 2, radius), in
#: normalised (height, lateral) coordinates; lateral + = subject's left.
CAPSULES = (
    ((0.04, 0.10), (0.48, 0.05), 0.045),  # left leg, feet apart
    ((0.04, -0.10), (0.48, -0.05), 0.045),  # right leg
    ((0.47, 0.0), (0.80, 0.0), 0.095),  # torso
    ((0.80, 0.14), (0.48, 0.32), 0.032),  # left arm, abducted ~30 degrees
    ((0.80, -0.14), (0.48, -0.32), 0.032),  # right arm
    ((0.80, 0.0), (0.88, 0.0), 0.035),  # neck
    ((0.91, 0.0), (0.94, 0.0), 0.06),  # head
)


def body_silhouette(n, *, rng=0):
    """(n, 2) points uniform inside the union of :data:`CAPSULES`."""
    rng = np.random.default_rng(rng)
    lo, hi = np.array([-0.02, -0.40]), np.array([1.02, 0.40])
    chunks, have = [], 0
    while have < n:
        cand = lo + (hi - lo) * rng.random((2 * n, 2))
        inside = np.zeros(len(cand), dtype=bool)
        for a, b, r in CAPSULES:
            a, b = np.asarray(a), np.asarray(b)
            t = np.clip((cand - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
            inside |= np.linalg.norm(cand - (a + t[:, None] * (b - a)), axis=1) < r
        chunks.append(cand[inside])
        have += int(inside.sum())
    return np.vstack(chunks)[:n]


def timed(fn, repeats):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return times, result


def summary(name, times):
    return (
        f"{name:<28} min {min(times):7.3f} s  median {statistics.median(times):7.3f} s  "
        f"max {max(times):7.3f} s  ({len(times)} runs)"
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="25 k points, fewer repeats")
    parser.add_argument("--points", type=int, default=None, help="number of points")
    parser.add_argument("--alpha", type=float, default=0.025, help="hull radius")
    parser.add_argument("--repeats", type=int, default=None, help="runs of alpha_hull")
    parser.add_argument("--ref-repeats", type=int, default=None, help="runs of alphashape")
    args = parser.parse_args(argv)
    n = args.points or (25_000 if args.quick else 250_000)
    repeats = args.repeats or (3 if args.quick else 7)
    ref_repeats = args.ref_repeats or 1

    points = body_silhouette(n, rng=0)
    print(f"{n} points, alpha = {args.alpha} (alphashape parameter {1 / args.alpha:g})")
    fast_times, fast = timed(lambda: alpha_hull(points, alpha=args.alpha), repeats)
    qhull_times, qhull = timed(
        lambda: alpha_hull(points, alpha=args.alpha, triangulation="qhull"), repeats
    )
    ref_times, ref = timed(lambda: alpha_hull_reference(points, alpha=args.alpha), ref_repeats)
    print(summary("geomark alpha_hull (GEOS)", fast_times))
    print(summary("alpha_hull Qhull", qhull_times))
    print(summary("alphashape.alphashape", ref_times))
    speedup = statistics.median(ref_times) / statistics.median(fast_times)
    area_diff = abs(fast.area - ref.area) / ref.area
    sym_diff = fast.symmetric_difference(ref).area / ref.area
    print(f"speed-up (median / median)    {speedup:7.1f} x   (target >= 20 x)")
    # On a shared machine one slow alphashape run and a few fast ones can
    # meet different loads; the best runs are the least disturbed.
    print(f"speed-up (min / min)          {min(ref_times) / min(fast_times):7.1f} x")
    print(f"area      geomark {fast.area:.6f}  alphashape {ref.area:.6f}  diff {area_diff:.3%}")
    print(f"symmetric difference / area   {sym_diff:.3%}   (target <= 1 %)")
    qhull_speedup = statistics.median(ref_times) / statistics.median(qhull_times)
    print(
        f"Qhull variant: speed-up {qhull_speedup:.1f} x, symmetric difference "
        f"{qhull.symmetric_difference(ref).area / ref.area:.3%}, same polygon as GEOS': "
        f"{qhull.normalize().equals_exact(fast.normalize(), tolerance=0)}"
    )
    print(
        f"parts: geomark {len(getattr(fast, 'geoms', [fast]))}, holes "
        f"{sum(len(p.interiors) for p in getattr(fast, 'geoms', [fast]))}"
    )
    for size in (0.0025, 0.005, 0.01):
        dec_times, dec = timed(
            lambda s=size: alpha_hull(points, alpha=args.alpha, decimate=s), repeats
        )
        print(
            summary(f"alpha_hull decimate={size}", dec_times)
            + f"  sym diff {dec.symmetric_difference(ref).area / ref.area:.3%}"
        )


if __name__ == "__main__":
    main()
