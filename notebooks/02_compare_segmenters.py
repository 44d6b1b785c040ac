# ---
# jupyter:
#   jupytext:
#     formats: py:percent,ipynb
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 · Compare segmenters: SOM, K-means, LLE, FOREL, Litinskii–Romanov
#
# The thesis segments the projected body with a 1-D self-organising map and
# compares it with other ways of placing centres on the silhouette. In geomark
# the segmenter is one argument: anything with `fit(points2d)` that leaves
# `cluster_centers_` (or `nodes_`) can replace the SOM, and the rest of the
# pipeline — hull pruning, labelling, lift, checks — stays the same. Here, on
# the six shipped samples, the five of `geomark.cluster.SEGMENTERS`
# (docs/segmenters.md):
#
# - **SOM**: `gm.SOM1D(n_nodes=22)`, the thesis' choice;
# - **K-means**: scikit-learn's, 22 centres;
# - **LLE**: locally linear embedding of a 2.5 % subsample, K-means in the
#   embedding, each cluster's mean point as its centre;
# - **FOREL** and **Litinskii–Romanov**: driven by a radius or a threshold
#   rather than a number of centres (their defaults give 20–26 on a body);
#   their centres are data points, so they never fall off the body.
#
# `geomark compare` (docs/compare.md) runs this comparison over a whole
# population; here it is taken apart.

# %%
import time

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

import geomark as gm
from geomark import pipeline, viz
from geomark.cluster import SEGMENTERS as REGISTRY

SAMPLES = [f"../data_samples/subject_{i:03d}" for i in range(6)]  # relative to notebooks/
SEED = 0
N_CENTRES = 22  # the thesis' SOM size, for the segmenters that take a number
NAMES = {"SOM": "som", "K-means": "kmeans", "LLE": "lle", "FOREL": "forel",
         "Litinskii–Romanov": "lr"}  # fmt: skip
SEGMENTERS = {name: REGISTRY[key](n_centres=N_CENTRES) for name, key in NAMES.items()}

# %% [markdown]
# ## Estimate every sample with every segmenter
#
# The stages that do not depend on the segmenter — preprocessing, projection,
# alpha hull, medial axis — run once per scan; then each segmenter's centres
# are pruned by the hull and labelled by two sets of rules:
#
# - `"thesis"`: the thesis' §3.3.4 rules, which place markers on the SOM
#   nodes themselves — the comparison the thesis made;
# - `"geomark"`: geomark's default rules, which read knees, hips, ankles, head
#   and arm joints from the medial axis, so the segmenter barely matters.
#
# This is `gm.estimate_markers(scan, segmenter=..., rules=...)` taken apart so
# that the common stages (and each segmenter's fit) are not repeated. Every segmenter is cloned and
# seeded from the same `rng`. A scan a segmenter cannot label (too few body
# parts found) is refused with a `gm.GeomarkError`; it is counted, not hidden.

# %%
RULES = ("thesis", "geomark")


def markers_from(segmentation, prepared, projection, outline, graph, rules, *, scan_name):
    """The markers one rule set makes of a segmentation, from the shared stages."""
    labelling = pipeline.label(segmentation, graph, outline, rules)
    lifted = pipeline.lift(labelling.to_array(), projection, outline)
    markers = pipeline.marker_set(
        prepared, [pipeline.Run(segmentation, labelling)], lifted,
        checks=pipeline.check(lifted, prepared), method=f"{rules} rules", scan=scan_name,
    )  # fmt: skip
    return {"markers": markers, "labelling": labelling}


results = {(name, rules): [] for name in SEGMENTERS for rules in RULES}
shared = []
for stem in SAMPLES:
    scan = gm.read_scan(f"{stem}.ply")
    truth = gm.truth_markers(gm.read_landmarks(f"{stem}.lnd"), scan=scan.name)
    prepared = pipeline.preprocess(scan, rng=SEED)
    projection = pipeline.project(prepared)
    outline = pipeline.hull(projection.points2d)
    graph = pipeline.skeleton(outline)
    shared.append((scan.name, projection, outline))
    for name, segmenter in SEGMENTERS.items():
        start = time.perf_counter()
        segmentation = pipeline.segment(projection.points2d, segmenter, outline, rng=SEED)
        common = {"scan": scan.name, "truth": truth, "segmentation": segmentation,
                  "segment_seconds": time.perf_counter() - start}  # fmt: skip
        for rules in RULES:
            try:
                row = markers_from(
                    segmentation, prepared, projection, outline, graph, rules, scan_name=scan.name
                )
            except gm.GeomarkError as error:
                row = {"error": str(error)}
            results[name, rules].append(common | row)
for (name, rules), rows in results.items():
    failed = [r["scan"] for r in rows if "error" in r]
    print(f"{name:8} {rules:8} rules: {len(rows) - len(failed)} of {len(rows)} scans labelled"
          + (f" (refused: {', '.join(failed)})" if failed else ""))  # fmt: skip

# %% [markdown]
# ## The comparison table
#
# Marker errors are 3-D distances to the truth markers (mm); "flagged" counts
# markers carrying any flag (`inferred`, `implausible:<rule>`, ...); the time
# is the segmenter's fit alone (median over scans, wall seconds on this
# machine; the shared stages take about a second per scan).

# %%
summary = {}
lines = [
    "| segmenter | rules | scans | mean (mm) | median (mm) | max (mm) | flagged | fit (s) |",
    "|---|---|---:|---:|---:|---:|---:|---:|",
]
for (name, rules), rows in results.items():
    done = [r for r in rows if "error" not in r]
    if not done:
        lines.append(f"| {name} | {rules} | 0 of {len(rows)} | | | | | |")
        continue
    table = gm.evaluate.error_table([r["markers"] for r in done], [r["truth"] for r in done])
    errors = table["errors"]
    summary[name, rules] = errors
    flagged = sum(bool(f) for r in done for f in r["markers"].flags.values())
    lines.append(
        f"| {name} | {rules} | {len(done)} of {len(rows)} | {np.nanmean(errors):.1f} "
        f"| {np.nanmedian(errors):.1f} | {np.nanmax(errors):.1f} | {flagged} "
        f"| {np.median([r['segment_seconds'] for r in done]):.2f} |"
    )
display(Markdown("\n".join(lines)))

# %% [markdown]
# With the thesis' rules the segmenter decides where the markers go; with
# geomark's, markers come from the medial axis and the segmenter only feeds
# the arm and shoulder fallbacks — on these scans they give (nearly) the same
# markers:

# %%
som = summary["SOM", "geomark"]
for name in SEGMENTERS:
    if (name, "geomark") in summary:
        difference = np.nanmax(np.abs(summary[name, "geomark"] - som))
        print(f"{name}: largest difference from the SOM's errors, geomark rules: "
              f"{difference:.1f} mm")  # fmt: skip

# %% [markdown]
# Per marker (mean error over the scans, mm), beside the thesis' Table 9 (its
# SOM with its rules on real CAESAR scans — different data, for scale only):

# %%
columns = [key for key in summary if key[1] == "thesis"] + [("SOM", "geomark")]
columns = [key for key in columns if key in summary]
lines = [
    "| marker | " + " | ".join(f"{n} ({r})" for n, r in columns) + " | thesis Table 9 |",
    "|---|" + "---:|" * (len(columns) + 1),
]
for i, marker in enumerate(gm.MARKER_NAMES):
    cells = " | ".join(f"{np.nanmean(summary[key][:, i]):.1f}" for key in columns)
    lines.append(f"| {marker} | {cells} | {gm.evaluate.THESIS_TABLE9_ROWS[marker][0]:.1f} |")
display(Markdown("\n".join(lines)))

# %%
fig, ax = plt.subplots(figsize=(11, 4))
width = 0.8 / len(columns)
for k, key in enumerate(columns):
    x = np.arange(len(gm.MARKER_NAMES)) + (k - (len(columns) - 1) / 2) * width
    ax.bar(x, np.nanmean(summary[key], axis=0), width, label=f"{key[0]} ({key[1]} rules)")
ax.set_xticks(np.arange(len(gm.MARKER_NAMES)))
ax.set_xticklabels([m.replace("_", "\n") for m in gm.MARKER_NAMES], fontsize=8)
ax.set_ylabel("mean 3-D error (mm)")
ax.set_title(f"marker error by segmenter, {len(SAMPLES)} shipped samples")
ax.legend(fontsize="small")
plt.show()

# %% [markdown]
# ## What each segmenter placed
#
# The centres of each segmenter on the same scan, pruned by the same alpha
# hull, and the markers the thesis' rules made of them. The SOM's chain of
# nodes follows the limbs; K-means cuts the silhouette into compact patches;
# LLE's clusters follow the limbs too, from a subsample; FOREL's and
# Litinskii–Romanov's centres are points of the scan.

# %%
index = 0
scan_name, projection, outline = shared[index]
points2d = projection.points2d[:: max(1, len(projection.points2d) // 15_000)]
fig, axes = plt.subplots(1, len(SEGMENTERS), figsize=(3.2 * len(SEGMENTERS), 6), sharey=True)
for ax, name in zip(axes, SEGMENTERS):
    row = results[name, "thesis"][index]
    ax.set_title(f"{name}, {scan_name}")
    ax.set_aspect("equal")
    ax.scatter(points2d[:, 1], points2d[:, 0], s=0.2, c="0.75")
    if "error" in row:
        ax.set_xlabel(row["error"][:50])
        continue
    seg, markers2d = row["segmentation"], row["labelling"].to_array()
    pruned = seg.centres[~seg.centre_keep]
    ax.plot(seg.kept[:, 1], seg.kept[:, 0], "o", c="tab:red", ms=4, label="centres kept")
    ax.plot(pruned[:, 1], pruned[:, 0], "x", c="k", ms=6, label="pruned")
    ax.plot(markers2d[:, 1], markers2d[:, 0], "*", c="tab:green", ms=9, label="markers")
    ax.legend(loc="upper left", fontsize="small")
plt.show()

# %% [markdown]
# The same in one call, with all the stage panels of `viz.plot_stages`
# (K-means with the thesis' rules, first scan, against its truth):

# %%
scan = gm.read_scan(f"{SAMPLES[index]}.ply")
markers, stages = gm.estimate_markers(
    scan,
    method="skeleton",
    segmenter=SEGMENTERS["K-means"],
    rules="thesis",
    rng=SEED,
    return_stages=True,
)
viz.plot_stages(stages, truth=results["K-means", "thesis"][index]["truth"])

# %% [markdown]
# ## Try
#
# - `N_CENTRES` (the thesis sweeps the SOM size; 22 was its choice);
# - `gm.SOM1D(n_nodes=22, init="random")`, or other clusterers with
#   `cluster_centers_`: `MiniBatchKMeans`, `BisectingKMeans`;
# - single rule changes, e.g. `gm.LabelRules().replace(arm_rule=...)`, to see
#   which markers follow the segmenter (`geomark.label.RULE_NAMES` lists them).
