"""Benchmark: geomark's voxel thinning and platform RANSAC against Open3D's, side by side.

Issue "One pipeline of named stages", item 6: should Open3D's
``voxel_down_sample`` and ``segment_plane`` replace geomark's own
:func:`geomark.preprocess.voxel_downsample_mask` and
:func:`geomark.preprocess.ransac_plane`? On a 250 k-point scan with its
platform in view (data_samples/subject_002.ply) this prints, over interleaved
repeats (ours, Open3D, ours, ...):

1. voxel downsampling at 5 and 10 mm: min / median / max seconds from the
   numpy array to the numpy result, and the points kept;
2. the platform plane fit on the points the pipeline searches (the lowest
   150 mm of the scan), same distance threshold (8 mm) and iterations (300):
   min / median / max seconds;
3. determinism: the same seed twice in one process, and in fresh processes
   with 1 and with 2 OpenMP threads (same plane? same inliers?);
4. agreement of the planes found: angle between the normals, offset
   difference, inlier counts, shared inliers of the first plane; and the
   platform the pipeline's search (:func:`geomark.preprocess.find_floor`)
   finds with either fitter: floor height and normal, and its time.

Run: ``taskset -c 0 .venv/bin/python benchmarks/bench_preprocess.py [--repeats 11]
[--scan FILE]``.
"""

from __future__ import annotations

import argparse
import os

# one core for the timings: thread counts must be fixed before numpy / Open3D load
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import hashlib  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCAN = ROOT / "data_samples" / "subject_002.ply"
THRESHOLD, N_ITER, SEED = 8.0, 300, 0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=11)
    parser.add_argument("--scan", default=str(DEFAULT_SCAN))
    parser.add_argument("--plane-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    points, low = load(args.scan)
    if args.plane_only:  # child process of the thread-count check, on every core
        os.sched_setaffinity(0, range(os.cpu_count()))
        print(
            json.dumps(
                {"ours": fingerprint(*ours_plane(low)), "open3d": fingerprint(*o3d_plane(low))}
            )
        )
        return
    print(f"scan: {args.scan} ({len(points):,} points); plane search set: {len(low):,} points")
    print(f"threads: OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}, repeats {args.repeats}")
    tasks = {}
    for size in (5.0, 10.0):
        tasks[f"voxel {size:g} mm"] = (
            lambda size=size: int(ours_voxel(points, size).sum()),
            lambda size=size: len(o3d_voxel(points, size)),
        )
    tasks["platform plane"] = (lambda: ours_plane(low), lambda: o3d_plane(low))
    tasks["platform search"] = (lambda: platform(points), lambda: platform(points, o3d_plane))
    print("\n| task | ours median (min–max) s | Open3D median (min–max) s | kept: ours / Open3D |")
    print("|---|---:|---:|---:|")
    for name, (ours, theirs) in tasks.items():
        times = {"ours": [], "open3d": []}
        results = {}
        ours(), theirs()  # warm-up
        for _ in range(args.repeats):
            for key, fn in (("ours", ours), ("open3d", theirs)):
                start = time.perf_counter()
                results[key] = fn()
                times[key].append(time.perf_counter() - start)
        if isinstance(results["ours"], int):
            kept = f"{results['ours']:,} / {results['open3d']:,} points"
        elif name == "platform search":
            kept = " / ".join(f"floor {r[0]:.2f} mm, {r[1]:,} removed" for r in results.values())
        else:
            kept = f"{len(results['ours'][1]):,} / {len(results['open3d'][1]):,} inliers"
        print(f"| {name} | {summary(times['ours'])} | {summary(times['open3d'])} | {kept} |")
    report_planes(points, low, args.scan)


def load(path):
    """The scan (mm) and the points the platform search fits planes to (lowest 150 mm)."""
    from geomark.io import read_scan

    points = read_scan(path).points
    heights = points[:, 2]
    return points, points[heights < np.percentile(heights, 0.05) + 150.0]


def ours_voxel(points, size):
    from geomark.preprocess import voxel_downsample_mask

    return voxel_downsample_mask(points, size)


def o3d_voxel(points, size):
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(cloud.voxel_down_sample(size).points)


def ours_plane(points, seed=SEED):
    from geomark.preprocess import ransac_plane

    model, inliers = ransac_plane(points, threshold=THRESHOLD, n_iter=N_ITER, rng=seed)
    return np.asarray(model), np.asarray(inliers)


def o3d_plane(points, seed=SEED):
    import open3d as o3d

    o3d.utility.random.seed(seed)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    model, inliers = cloud.segment_plane(
        distance_threshold=THRESHOLD, ransac_n=3, num_iterations=N_ITER
    )
    return np.asarray(model), np.sort(np.asarray(inliers))


def platform(points, fitter=None):
    """(floor height, points removed, normal) of the pipeline's platform search.

    ``fitter`` replaces :func:`geomark.preprocess.ransac_plane` (same threshold,
    300 iterations) for the run.
    """
    from geomark import preprocess

    original = preprocess.ransac_plane
    if fitter is not None:
        preprocess.ransac_plane = lambda pts, *, threshold, rng: fitter(pts)
    try:
        floor, above, normal = preprocess.find_floor(points, np.array([0.0, 0.0, 1.0]), rng=SEED)
    finally:
        preprocess.ransac_plane = original
    return floor, int((~above).sum()), normal


def fingerprint(model, inliers):
    model = model * np.sign(model[2])
    return {
        "model": [round(float(v), 9) for v in model],
        "inliers": len(inliers),
        "hash": hashlib.sha1(np.sort(inliers).astype(np.int64).tobytes()).hexdigest()[:12],
    }


def report_planes(points, low, scan):
    ours, theirs = ours_plane(low), o3d_plane(low)
    same_ours = fingerprint(*ours) == fingerprint(*ours_plane(low))
    same_theirs = fingerprint(*theirs) == fingerprint(*o3d_plane(low))
    children = {}
    for threads in (1, 2):
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        runs = [
            json.loads(
                subprocess.run(
                    [sys.executable, __file__, "--plane-only", "--scan", scan],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                ).stdout
            )
            for _ in range(3)
        ]
        children[threads] = runs
    print("\nDeterminism (seed 0): same plane and inliers")
    for key, same in (("ours", same_ours), ("open3d", same_theirs)):
        fresh = {json.dumps(run[key], sort_keys=True) for t in (1, 2) for run in children[t]}
        per_thread = {
            t: len({json.dumps(run[key], sort_keys=True) for run in children[t]}) for t in (1, 2)
        }
        print(
            f"- {key}: twice in one process {'yes' if same else 'NO'}; 3 fresh processes with "
            f"1 thread: {per_thread[1]} distinct result(s), with 2 threads: {per_thread[2]}; "
            f"all 6 alike: {'yes' if len(fresh) == 1 else 'NO'}"
        )
    a, b = ours[0] * np.sign(ours[0][2]), theirs[0] * np.sign(theirs[0][2])
    angle = np.degrees(np.arccos(min(1.0, abs(a[:3] @ b[:3]) / np.linalg.norm(b[:3]))))
    shared = len(np.intersect1d(ours[1], theirs[1]))
    print("\nPlane found (normal up, ax + by + cz + d = 0):")
    print(f"- ours:   {np.round(a, 4).tolist()}, {len(ours[1]):,} inliers")
    print(f"- Open3D: {np.round(b, 4).tolist()}, {len(theirs[1]):,} inliers")
    print(
        f"- angle between normals {angle:.3f}°, offset difference {abs(a[3] - b[3]):.2f} mm, "
        f"shared inliers {shared:,} ({shared / max(len(ours[1]), len(theirs[1])):.1%})"
    )
    print("\nPlatform search (find_floor) with each fitter:")
    for key, fitter in (("ours", None), ("Open3D", o3d_plane)):
        floor, removed, normal = platform(points, fitter)
        normal = "none (walls only)" if normal is None else np.round(normal, 5).tolist()
        print(f"- {key}: floor {floor:.3f} mm, top's normal {normal}, {removed:,} points removed")


def summary(times):
    return f"{statistics.median(times):.4f} ({min(times):.4f}–{max(times):.4f})"


if __name__ == "__main__":
    main()
