"""The segmenters of geomark.cluster compared over a synthetic population.

Runs :func:`geomark.compare.compare_segmenters` over every scan of a folder
(each with its ``.lnd`` beside it) and prints the population table (markdown,
the one in docs/compare.md) and, per segmenter, where its centres fell
outside the body: the share of runs with any centre outside and the median
normalised height of those centres (thesis Fig. 10: k-means means under the
armpits, at ~0.7 of stature). ``--out`` writes table.md, table.csv and the
figures of the first ``--figures`` scans there.

Make the population first (about two minutes)::

    .venv/bin/geomark synth --n 50 --out /tmp/cmp50 --seed 11

Run: ``.venv/bin/python benchmarks/compare_population.py /tmp/cmp50 [--seeds 5]
[--segmenters som,kmeans,lle,lr,forel] [--rules thesis] [--out DIR] [--figures 3]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from geomark.compare import compare_segmenters


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="scans with <stem>.lnd beside them")
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per segmenter")
    parser.add_argument("--segmenters", help="comma-separated (default: all registered)")
    parser.add_argument("--rules", default="thesis", help="labelling preset (default thesis)")
    parser.add_argument("--out", type=Path, help="write table.md, table.csv and figures here")
    parser.add_argument("--figures", type=int, default=3, help="figures of the first N scans")
    args = parser.parse_args(argv)
    names = args.segmenters.split(",") if args.segmenters else None

    start = time.perf_counter()
    result = compare_segmenters(
        [args.folder], names=names, seeds=range(args.seeds), rules=args.rules,
        progress=lambda done, total: print(f"\r{done}/{total} scans", end="", file=sys.stderr),
    )  # fmt: skip
    seconds = time.perf_counter() - start
    print(file=sys.stderr)
    table = result.to_markdown()
    print(table)
    print()
    print(f"wall time {seconds:.0f} s for {len(result.scans)} scans")
    print()
    print("| segmenter | runs with a centre outside | median height of outside centres |")
    print("|---|---:|---:|")
    for name in result.names:
        runs = [run for scan in result.scans for run in scan.results[name].runs]
        segmented = [run for run in runs if run.outside is not None]
        heights = [h for run in segmented for h in run.centres[run.outside, 0]]
        any_outside = np.mean([run.outside.any() for run in segmented]) if segmented else np.nan
        height = f"{np.median(heights):.2f}" if heights else "–"
        print(f"| {name} | {any_outside:.0%} | {height} |")
    if args.out is not None:
        from geomark.viz import plot_segmenter_comparison

        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "table.md").write_text(table + "\n", encoding="utf-8")
        result.write_csv(args.out / "table.csv")
        for scan in result.scans[: args.figures]:
            plot_segmenter_comparison(scan, path=args.out / f"{scan.scan}.png")


if __name__ == "__main__":
    main()
