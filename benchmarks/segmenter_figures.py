"""The numbers and figures of docs/segmenters.md: threshold sweeps, clusters per scan.

Prints, for every scan in data_samples/, the clusters the threshold-driven
segmenters find at their defaults (three seeds) and how many k-means centres
fall outside the alpha hull; prints the plateaus of the thesis' checks (five
compact clusters, IRIS); and draws

- docs/figures/segmenters/sweeps.png: clusters against threshold, Litinskii-Romanov
  and FOREL, on the five clusters, IRIS and a body;
- docs/figures/segmenters/centres.png: each segmenter's centres on a body.

Run: ``.venv/bin/python benchmarks/segmenter_figures.py``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from sklearn.datasets import load_iris  # noqa: E402

import geomark as gm  # noqa: E402
from geomark import pipeline  # noqa: E402
from geomark.cluster import SEGMENTERS, kmeans_centres, threshold_sweep  # noqa: E402
from geomark.shape.hull import prune_nodes  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "figures" / "segmenters"
FIVE_CENTRES = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0], [5.0, 5.0]])


def plateaus(thresholds, counts, *, min_width):
    """(count, first, last threshold) of runs of equal counts at least ``min_width`` wide."""
    runs = []
    for t, k in zip(thresholds, counts):
        if runs and runs[-1][0] == k:
            runs[-1][2] = float(t)
        else:
            runs.append([int(k), float(t), float(t)])
    return [tuple(r) for r in runs if r[2] - r[1] >= min_width - 1e-9]


def body(path):
    prepared = pipeline.preprocess(gm.read_scan(path), rng=0)
    points2d = pipeline.project(prepared).points2d
    return points2d, pipeline.hull(points2d)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    blobs = np.vstack([rng.normal(c, 0.5, (50, 2)) for c in FIVE_CENTRES])
    iris = load_iris().data
    sweeps = {
        "five compact clusters": (blobs, np.round(np.arange(0.1, 12.01, 0.1), 2)),
        "IRIS (raw features)": (iris, np.round(np.arange(0.05, 4.01, 0.05), 2)),
    }
    scans = sorted((ROOT / "data_samples").glob("subject_*.ply"))
    bodies = {}
    for path in scans:
        bodies[path.stem] = body(path)
        points2d, outline = bodies[path.stem]
        row = [f"{path.stem} ({len(points2d)} points):"]
        for name in ("lr", "forel"):
            counts = [
                len(SEGMENTERS[name](random_state=seed).fit(points2d).cluster_centers_)
                for seed in range(3)
            ]
            row.append(f"{name} {counts}")
        for k in (13, 22):
            off = [
                int((~prune_nodes(kmeans_centres(points2d, k, rng=s)[0], outline.polygon)).sum())
                for s in range(5)
            ]
            row.append(f"k-means {k} off-hull {off}")
        print("  ".join(row))

    points2d, outline = bodies["subject_001"]
    sweeps["body (subject_001)"] = (points2d, np.round(np.arange(0.02, 0.301, 0.01), 3))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    for ax, (title, (data, thresholds)) in zip(axes, sweeps.items()):
        for method, style in (("lr", "-"), ("forel", "--")):
            counts = threshold_sweep(data, thresholds, method=method, rng=0)
            print(f"{title}, {method}: plateaus {plateaus(thresholds, counts, min_width=0.3)}")
            ax.step(thresholds, counts, style, where="post", label=method)
        ax.set_yscale("log")
        ax.set_title(title)
        ax.set_xlabel("threshold T / radius R")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("clusters")
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(OUT / "sweeps.png", dpi=90)

    fig, axes = plt.subplots(1, len(SEGMENTERS), figsize=(12, 4.2), sharey=True)
    shown = points2d[np.random.default_rng(0).permutation(len(points2d))[:8000]]
    for ax, (name, factory) in zip(axes, SEGMENTERS.items()):
        seg = pipeline.segment(points2d, factory(), outline, rng=0)
        ax.scatter(shown[:, 1], shown[:, 0], s=0.2, c="0.7")
        ax.scatter(*seg.centres[seg.centre_keep][:, ::-1].T, s=12, c="tab:blue")
        ax.scatter(*seg.centres[~seg.centre_keep][:, ::-1].T, s=24, c="tab:red", marker="x")
        ax.set_title(f"{name}: {len(seg.centres)} ({int((~seg.centre_keep).sum())} off)")
        ax.set_aspect("equal")
        ax.set_xticks([])
    axes[0].set_ylabel("height (normalised)")
    fig.tight_layout()
    fig.savefig(OUT / "centres.png", dpi=90)
    print(f"wrote {OUT / 'sweeps.png'} and {OUT / 'centres.png'}")


if __name__ == "__main__":
    main()
