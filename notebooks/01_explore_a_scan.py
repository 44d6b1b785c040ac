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
# # 01 · Explore one scan, stage by stage
#
# geomark finds 13 joint-centre markers (head, shoulders, elbows, wrists, hip
# joint centres, knees, ankles) in the point cloud of one standing person. Its
# two methods share these stages, after M. J. Maier's 2011 AFIT thesis:
# **maier2011** (the thesis: the SOM's nodes place the markers) and
# **skeleton** (the default: geomark's rules read the medial axis and the hull):
#
# ```
# scan → preprocess → project ─┬→ hull → skeleton ─┐
#                              └→ segment (SOM) ───┴→ label → lift → check → markers
# ```
#
# Every stage is a plain function of `geomark.pipeline` returning a small frozen
# result. This notebook runs them one at a time on a shipped sample, draws what
# each one produced, names the parameters worth changing, and compares the
# markers with the truth computed from the scan's CAESAR landmarks.
#
# The sample is synthetic (an anny body fitted to a real ANSUR II adult, seen
# by a simulated four-head scanner); see `data_samples/README.md`.

# %%
import time

import matplotlib.pyplot as plt
import numpy as np

import geomark as gm
from geomark import pipeline, viz
from geomark.shape.hull import hull_parts

SAMPLE = "../data_samples/subject_000"  # paths are relative to notebooks/
SEED = 0  # every random step takes a seed: the same seed, the same markers


def coronal(ax, points2d, title, *, max_points=15_000):
    """Draw projected points as the thesis does: seen from the front, height up."""
    step = max(1, len(points2d) // max_points)
    ax.scatter(points2d[::step, 1], points2d[::step, 0], s=0.2, c="0.7", linewidths=0)
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.set_xlabel("lateral (+ subject's left)")
    ax.set_ylabel("normalised height")
    return ax


def draw_hull(ax, polygon, **style):
    for part in hull_parts(polygon):
        for ring in (part.exterior, *part.interiors):
            xy = np.asarray(ring.coords)
            ax.plot(xy[:, 1], xy[:, 0], **({"c": "tab:blue", "lw": 1} | style))


# %% [markdown]
# ## 1 · Read the scan
#
# `gm.read_scan` reads PLY, PCD, XYZ/PTS/TXT/CSV, NPY/NPZ and meshes
# (OBJ/OFF/STL, sampled), checking every header against its data. The points
# stay in the file's own frame and units.

# %%
scan = gm.read_scan(f"{SAMPLE}.ply")
truth = gm.truth_markers(gm.read_landmarks(f"{SAMPLE}.lnd"), scan=scan.name)
print(f"{scan.name}: {len(scan)} points, units {scan.units or 'detected from size'}")
low, high = scan.points.min(axis=0), scan.points.max(axis=0)
print(f"bounding box (file units): {low.round(0)} to {high.round(0)}")

# %% [markdown]
# ## 2 · Preprocess: millimetres, the CAESAR frame, no floor, no outliers
#
# `pipeline.preprocess` detects the units from the body's size, drops outliers,
# finds and removes the platform or floor, turns the body into the CAESAR frame
# (z up, x to the subject's left, y to the back, floor at z = 0) and checks that
# the cloud is one whole standing person (a box, two people or a scan without
# feet is refused with a one-line `gm.NotAHumanScanError`).
#
# **Parameters to try** (`params=`, the keywords of `gm.prepare_scan`):
# `remove_platform` (`"auto"`, `"ransac"`, `"none"`, a height, a CAESAR site name),
# `voxel_size` (mm, thins the cloud first — faster, coarser),
# `remove_outliers` (`"density"`, `"statistical"`, `False`), `units`.

# %%
start = time.perf_counter()
prepared = pipeline.preprocess(scan, {"voxel_size": None}, rng=SEED)
print(
    f"{len(prepared.points)} points kept, stature {prepared.stature:.0f} mm, "
    f"confidence {prepared.confidence:.2f}; removed: {prepared.removed}"
)

fig, axes = plt.subplots(1, 2, figsize=(8, 6), sharey=True)
for ax, (i, label) in zip(axes, [(0, "x (subject's left)"), (1, "y (subject's back)")]):
    step = max(1, len(prepared.points) // 15_000)
    ax.scatter(prepared.points[::step, i], prepared.points[::step, 2], s=0.2, c="0.5")
    ax.set_aspect("equal")
    ax.set_xlabel(f"{label}, mm")
axes[0].set_ylabel("z (up), mm")
axes[0].set_title("front")
axes[1].set_title("side")
plt.show()

# %% [markdown]
# ## 3 · Project onto the coronal plane (thesis §3.3.1)
#
# The body's principal axes (PCA) give its coronal plane; heights are divided
# by the stature and the lateral axis centred, the thesis' normalised space.
# Every 2-D stage below works on these points; the depth is kept for the lift
# back to 3-D. This stage has no parameters.

# %%
projection = pipeline.project(prepared)
points2d = projection.points2d
coronal(plt.figure(figsize=(4, 7)).gca(), points2d, "projected points (thesis Fig. 32)")
plt.show()

# %% [markdown]
# ## 4 · The alpha hull (thesis §3.3.3)
#
# The outline of the projected body: the union of discs of radius α that hold
# no point. α = 0.025 of stature closes the gaps between the points without
# bridging the gap between arm and torso. Holes (closed-off gaps between arms
# and torso) are kept in `polygon` and filled in `solid`.
#
# **Parameters to try**: `alpha` (try 0.015 and 0.05: too small and the outline
# breaks into pieces, too large and the arms merge with the torso), `decimate`
# (interior thinning; `None` is the exact hull, ~3× slower, same polygon here).

# %%
outline = pipeline.hull(points2d, alpha=0.025)
ax = coronal(plt.figure(figsize=(4, 7)).gca(), points2d, "alpha hull")
draw_hull(ax, outline.polygon)
plt.show()
print(
    f"hull area {outline.polygon.area:.4f}, holes: "
    f"{sum(len(p.interiors) for p in hull_parts(outline.polygon))}"
)

# %% [markdown]
# ## 5 · The medial axis (skeleton)
#
# The hull's medial axis as a graph: horizontal and vertical scan lines across
# the outline, their midpoints joined (the thesis' choice), or a pruned Voronoi
# medial axis. Its end points are the limbs' ends, its junctions the shoulders
# and the crotch.
#
# **Parameters to try**: `kind` (`"scanline"`, `"voronoi"`), `spacing` (scan-line
# spacing in normalised units; 0.005 ≈ 9 mm on this body).

# %%
graph = pipeline.skeleton(outline, kind="scanline", spacing=0.005)
ax = coronal(plt.figure(figsize=(4, 7)).gca(), points2d, "medial axis")
draw_hull(ax, outline.polygon, lw=0.5)
nodes = np.asarray(graph.nodes)
for a, b in np.asarray(graph.edges):
    ax.plot(nodes[[a, b], 1], nodes[[a, b], 0], "-", c="tab:red", lw=1)
ends = graph.endpoints()
ax.plot(nodes[ends, 1], nodes[ends, 0], "o", c="k", ms=4, label="end points")
ax.legend(loc="upper left")
plt.show()
print(f"{len(nodes)} nodes, {len(ends)} end points, {len(graph.junctions())} junctions")

# %% [markdown]
# ## 6 · Train the self-organising map (thesis §3.3.2)
#
# A 1-D SOM of 22 nodes is trained on the projected points: a chain of nodes
# that spreads over the silhouette. Nodes (and the links' midpoints) outside
# the hull are pruned — they sit in the gaps between limbs. Any clusterer with
# `fit(points2d)` leaving `cluster_centers_` can take its place (notebook 02).
#
# **Parameters to try**: `n_nodes` (the thesis sweeps it; 22 is its choice),
# `n_iter`, `sigma0` (initial neighbourhood width), `learning_rate`, `init`
# (`"pca"` or `"random"`), and the seed — the SOM is the only random stage.

# %%
som = gm.SOM1D(n_nodes=22)
segmentation = pipeline.segment(points2d, som, outline, rng=SEED)
centres, links = segmentation.centres, segmentation.links
ax = coronal(plt.figure(figsize=(4, 7)).gca(), points2d, "SOM, pruned by the hull")
draw_hull(ax, outline.polygon, lw=0.5)
for (a, b), keep in zip(links, segmentation.link_keep):
    ax.plot(centres[[a, b], 1], centres[[a, b], 0], "-" if keep else ":", c="tab:red", lw=1)
keep = segmentation.centre_keep
ax.plot(centres[keep, 1], centres[keep, 0], "o", c="tab:red", ms=4, label="kept")
ax.plot(centres[~keep, 1], centres[~keep, 0], "x", c="k", ms=6, label="pruned")
ax.legend(loc="upper left")
plt.show()
print(f"{keep.sum()} of {len(centres)} nodes kept")

# %% [markdown]
# ## 7 · Label the markers (thesis §3.3.4)
#
# Anthropometric rules split the skeleton into head, arms, legs and torso and
# place the 13 markers in the coronal plane. geomark's rules (the `skeleton`
# method) read the medial axis and the hull: knees and hips at their mean
# heights, ankles, head and arm joints on the limbs' axes. A marker that could
# only be guessed is flagged `inferred`.
#
# **Parameters to try**: a `gm.LabelRules` — the presets `"geomark"` (default)
# and `"thesis"` (method `maier2011`: the kept SOM nodes place the markers,
# docs/maier2011.md), or changes such as
# `gm.LabelRules().replace(knee_height=0.25)`.

# %%
rules = gm.LabelRules()
print(rules)
labelling = pipeline.label(segmentation, graph, outline, rules)
print("parts found:", sorted(k for k in labelling.parts if k != "labels"))
print("flags:", {k: v for k, v in labelling.flags.items() if v} or "none")

# %% [markdown]
# ## 8 · Lift back to 3-D and check the anatomy
#
# `pipeline.lift` gives each 2-D marker the depth of the body's points near it
# and turns it back into the CAESAR frame (mm); `pipeline.check` flags what no
# adult's anatomy allows (`implausible:<rule>`: asymmetry, segment lengths out
# of the ANSUR II range, hips outside the pelvis...). `pipeline.marker_set` puts
# the markers back in the scan's own frame and units.
#
# **Parameter to try**: `depth_radius` (normalised search radius for the depth).

# %%
lifted = pipeline.lift(labelling.to_array(), projection, outline, depth_radius=0.01)
checks = pipeline.check(lifted, prepared)
run = pipeline.Run(segmentation, labelling)
markers = pipeline.marker_set(
    prepared,
    [run],
    lifted,
    checks=checks,
    method="skeleton",
    scan=scan.name,
    seconds=time.perf_counter() - start,
)
print({name: flags for name, flags in markers.flags.items() if flags} or "no flags")

# %% [markdown]
# ## 9 · All the stages in one figure, against the truth
#
# `viz.plot_stages` draws the thesis-style panels of one estimate from a
# `pipeline.Stages`. Here it is assembled from the results above;
# `gm.estimate_markers(scan, return_stages=True)` returns the same object.

# %%
stages = pipeline.Stages(
    prepared, projection, outline, graph, (run,), lifted, checks, markers, seconds={}
)
viz.plot_stages(stages, truth=truth)

# %% [markdown]
# The stage-by-stage composition is exactly what `gm.estimate_markers` does
# (with its own streams of random numbers drawn from the seed, so compare with
# the errors, not bit for bit):

# %%
errors = gm.evaluate.marker_errors(markers, truth)
one_call = gm.estimate_markers(scan, rng=SEED)
errors_one_call = gm.evaluate.marker_errors(one_call, truth)
print(f"{'marker':<16}{'stage by stage':>16}{'estimate_markers':>18}  (mm)")
for name, e, f in zip(gm.MARKER_NAMES, errors, errors_one_call):
    print(f"{name:<16}{e:>16.1f}{f:>18.1f}")
print(f"{'mean':<16}{np.nanmean(errors):>16.1f}{np.nanmean(errors_one_call):>18.1f}")
assert np.nanmean(errors) < 60, "the markers should be within a few cm of the truth"

# %% [markdown]
# ## 10 · The interactive 3-D view
#
# `viz.show3d` draws the scan (a random subset of points), the 13 markers and
# the truth with an error line from each truth marker to its estimate; drag to
# turn it, hover for names, flags and errors. It needs no internet: plotly's
# script travels with the notebook, and `path=` (or `viz.write_html`) writes the
# same view as one standalone HTML file — what `geomark estimate SCAN --html
# view.html` writes.

# %%
viz.show3d(scan, markers, truth, max_points=20_000, rng=SEED)

# %% [markdown]
# ## Things to try
#
# - another sample: `subject_002` stands on a platform with the CAESAR Italy
#   offset (floor at z = −1000 mm), `subject_004` misses a hand and forearm end
#   (watch the `inferred` flags);
# - `alpha=0.015` or `0.05` in step 4, `kind="voronoi"` in step 5;
# - `rules = "thesis"` in step 7 (the preset `geomark.label.THESIS_RULES`) — the
#   thesis' own rules, ~50 mm mean error on a synthetic population against
#   ~18 mm for geomark's (docs/maier2011.md);
# - the seed in step 6: with geomark's rules the markers do not move, since
#   they are read from the medial axis; with the thesis' they move by 20-60 mm,
#   which is why `method="maier2011"` averages 10 SOM runs.
