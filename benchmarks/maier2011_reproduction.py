"""The thesis' method reproduced: marker error, spread over seeds, Fig. 50's node sweep.

For every scan with truth in the ``--data`` folders (``geomark synth`` output, or any
``.ply`` with a ``.lnd`` or truth ``.json`` beside it), ``maier2011`` is run
with seeds 0..``--seeds``-1, and ``skeleton`` once beside it. Printed, as
Markdown:

* per marker: the mean error of ``maier2011`` (its estimate, the mean of 10
  SOM runs), of one SOM run alone (each of the seed-0 estimate's runs
  lifted by itself: what the thesis' Table 9 averages over), of
  ``skeleton``, and the thesis' Table 9 mean beside them;
* per marker: the spread over seeds (RMS distance of the seeds' estimates
  to their mean, mean over scans) of ``maier2011`` and of one SOM run;
* the median time per estimate;
* with ``--sweep``: quantisation and topographic error against the number
  of SOM nodes on the first scans' projections (the thesis' Fig. 50), and
  the figure, written to ``--figure``.

Run::

    .venv/bin/geomark synth --n 100 --out /tmp/pop100 --seed 21
    .venv/bin/python benchmarks/maier2011_reproduction.py --data /tmp/pop100 --seeds 10 \\
        --sweep --figure docs/figures/maier2011/som_sweep.png
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import geomark as gm
from geomark import pipeline
from geomark.cluster import node_count_sweep
from geomark.evaluate import THESIS_TABLE9, marker_errors
from geomark.markers import MARKER_NAMES

sys.path.insert(0, str(Path(__file__).resolve().parent))
from accuracy import read_truth  # noqa: E402

#: Node counts of the sweep (the thesis' Fig. 50 spans 5 to 40).
SWEEP_NODES = (5, 10, 15, 18, 20, 22, 25, 30, 35, 40)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", nargs="+", required=True, help="folders of scans with truth")
    parser.add_argument("--limit", type=int, default=0, help="first N scans only")
    parser.add_argument("--seeds", type=int, default=10, help="seeds per scan")
    parser.add_argument("--sweep", action="store_true", help="also the SOM node-count sweep")
    parser.add_argument("--sweep-scans", type=int, default=3, help="scans in the sweep")
    parser.add_argument("--figure", default=None, help="PNG of the sweep")
    args = parser.parse_args(argv)

    plys = [ply for folder in args.data for ply in sorted(Path(folder).glob("*.ply"))]
    plys = plys[: args.limit or None]
    thesis, single, skeleton, spread, spread_single, seconds = [], [], [], [], [], []
    for ply in plys:
        truth = read_truth(ply)
        if truth is None:
            continue
        scan = gm.read_scan(ply)
        estimates = []
        for seed in range(args.seeds):
            start = time.perf_counter()
            markers, stages = gm.estimate_markers(
                scan, method="maier2011", rng=seed, return_stages=True
            )
            seconds.append(time.perf_counter() - start)
            estimates.append(markers.to_array())
            if seed == 0:
                thesis.append(marker_errors(markers, truth))
                singles = [stages.markers_of([run]) for run in stages.runs]
                single.extend(marker_errors(one, truth) for one in singles)
                spread_single.append(_spread(np.array([one.to_array() for one in singles])))
        spread.append(_spread(np.array(estimates)))
        skeleton.append(marker_errors(gm.estimate_markers(scan, method="skeleton", rng=0), truth))
        print(f"{ply.name}: {np.nanmean(thesis[-1]):.1f} mm", file=sys.stderr)

    thesis, single, skeleton = (np.array(a) for a in (thesis, single, skeleton))
    spread, spread_single = np.array(spread), np.array(spread_single)
    print(f"{len(thesis)} scans from {', '.join(args.data)}; seeds 0..{args.seeds - 1}\n")
    print(
        "| marker | maier2011 (10 runs) | one SOM run | skeleton | thesis Table 9 | "
        "spread maier2011 | spread one run |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|")
    for i, name in enumerate(MARKER_NAMES):
        print(
            f"| {name} | {np.nanmean(thesis[:, i]):.1f} | {np.nanmean(single[:, i]):.1f} | "
            f"{np.nanmean(skeleton[:, i]):.1f} | {THESIS_TABLE9[name.split('_')[-1]]} | "
            f"{spread[:, i].mean():.1f} | {spread_single[:, i].mean():.1f} |"
        )
    print(
        f"| all | {np.nanmean(thesis):.1f} | {np.nanmean(single):.1f} | "
        f"{np.nanmean(skeleton):.1f} | {THESIS_TABLE9['all']} | {spread.mean():.1f} | "
        f"{spread_single.mean():.1f} |"
    )
    print(
        f"\nlargest per-marker spread (mean over scans): maier2011 "
        f"{spread.mean(axis=0).max():.1f} mm; median over scans "
        f"{np.median(spread, axis=0).max():.1f} mm"
    )
    print(f"median time per maier2011 estimate: {statistics.median(seconds):.2f} s")
    if args.sweep:
        _sweep(plys[: args.sweep_scans], args.figure)


def _spread(runs):
    """(13,) RMS distance of the runs' markers to their mean."""
    return np.sqrt(((runs - runs.mean(axis=0)) ** 2).sum(axis=-1).mean(axis=0))


def _sweep(plys, figure):
    """Thesis Fig. 50 on the projections of ``plys``: errors against node count."""
    rows = []
    for ply in plys:
        prepared = pipeline.preprocess(gm.read_scan(ply), rng=0)
        points2d = pipeline.project(prepared).points2d
        sample = points2d[np.random.default_rng(0).choice(len(points2d), 20_000, replace=False)]
        rows.append(node_count_sweep(sample, SWEEP_NODES, n_runs=10, rng=0))
    qe = np.mean([r["qe_mean"] for r in rows], axis=0)
    te = np.mean([r["te_mean"] for r in rows], axis=0)
    print(f"\nSOM node-count sweep ({len(plys)} scans, 10 runs each, normalised units)\n")
    print("| nodes | quantisation error | topographic error |")
    print("|---:|---:|---:|")
    for k, q, t in zip(SWEEP_NODES, qe, te):
        print(f"| {k} | {q:.4f} | {t:.3f} |")
    if figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 3.2))
        ax.plot(SWEEP_NODES, qe, "o-", label="quantisation error (eq. 34)")
        ax.set_xlabel("SOM nodes")
        ax.set_ylabel("quantisation error (normalised)")
        twin = ax.twinx()
        twin.plot(SWEEP_NODES, te, "s--", color="tab:red", label="topographic error (eq. 35)")
        twin.set_ylabel("topographic error", color="tab:red")
        ax.axvline(22, color="0.6", lw=0.8)
        ax.set_title("1-D SOM on projected body scans (thesis Fig. 50)", fontsize=9)
        fig.legend(loc="upper right", fontsize=7, bbox_to_anchor=(0.88, 0.88))
        fig.tight_layout()
        Path(figure).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(figure, dpi=110)


if __name__ == "__main__":
    main()
