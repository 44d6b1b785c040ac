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
# # 03 · A batch, its errors, Monte-Carlo spread and gender classification
#
# The thesis' chapter 4 on a small synthetic population, with the code that
# scales to thousands of scans:
#
# 1. make a population of procedural bodies with known joint centres;
# 2. estimate all of them with `geomark.batch.run_batch` (worker processes
#    here, a Dask cluster by changing one argument);
# 3. the error table (thesis Table 9) by gender, and how well the flags catch
#    the gross errors (`geomark.evaluate`);
# 4. the Monte-Carlo spread of the markers (`geomark.montecarlo`, thesis §4.2);
# 5. gender from the 12 segment lengths, the thesis' cases I–IV
#    (`geomark.classify`, Tables 10–13), beside the same protocol on ANSUR II.
#
# The bodies are `geomark.synth.procedural` bodies: capsules and ellipsoids
# with the proportions of real ANSUR II adults, sampled like a clean scan. They
# are quick to make and need no extra; `geomark synth` makes realistic anny
# bodies with simulated scanners for the real experiment (`docs/synth.md`).

# %%
# %matplotlib inline
import csv
import importlib.util
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from IPython.display import Markdown, display

import geomark as gm
from geomark import viz
from geomark.ansur import load_ansur
from geomark.batch import run_batch
from geomark.io import write_ply
from geomark.montecarlo import monte_carlo
from geomark.synth.procedural import make_body

SEED = 0
N_PER_GENDER = 12  # 24 bodies: enough for 5-fold cross-validation of 12 features
N_POINTS = 10_000  # points per body; real scans have ~250 k
WORK = Path(tempfile.mkdtemp(prefix="geomark-nb03-"))  # everything this notebook writes

# %% [markdown]
# ## 1 · A small population
#
# Each body takes the proportions of one ANSUR II adult, drawn at random, half
# men and half women. The scans are written as PLY files with a manifest (a CSV
# whose first column is `path`; `subject`, `gender` and `site` are optional) —
# the same input a survey's folder of scans would give.

# %%
rng = np.random.default_rng(SEED)
ansur = load_ansur()
people = np.concatenate([
    rng.choice(np.flatnonzero(ansur.male == male), size=N_PER_GENDER, replace=False)
    for male in (True, False)
])  # fmt: skip
bodies, truths, genders = {}, {}, {}
scans = WORK / "scans"
scans.mkdir()
with open(WORK / "manifest.csv", "w", newline="") as f:
    writer = csv.writer(f)
    writer.writerow(["path", "subject", "gender"])
    for i, person in enumerate(people):
        stem = f"body_{i:03d}"
        body = make_body(N_POINTS, person=int(person), rng=rng)
        write_ply(scans / f"{stem}.ply", body.points)
        bodies[stem], truths[stem] = body, body.truth
        genders[stem] = "male" if ansur.male[person] else "female"
        writer.writerow([f"scans/{stem}.ply", f"ansur_{person}", genders[stem]])
statures = [body.stature for body in bodies.values()]
print(f"{len(bodies)} bodies in {WORK}; statures {min(statures):.0f}–{max(statures):.0f} mm")

# %% [markdown]
# ## 2 · Estimate them all: `run_batch`
#
# `run_batch(inputs, out)` takes scan files, folders, globs or manifests and
# writes one marker JSON per scan, `summary.csv` (markers, features and flags
# of every scan, in input order) and `errors.csv` (one line per scan that
# failed; the batch goes on past them). Each scan's seed comes from its name,
# so the results do not depend on the workers or the order; `resume=True`
# skips what is done. The command line does the same (`geomark batch`).

# %%
progress = []
result = run_batch(
    [WORK / "manifest.csv"], WORK / "batch", workers=2, seed=SEED, progress=progress.append
)
print(f"{result.done} done, {result.failed} failed, {result.skipped} skipped in "
      f"{result.seconds:.1f} s ({result.scans_per_second:.1f} scans/s)")  # fmt: skip
print("tables:", result.summary.name, result.errors.name)
with open(result.summary, newline="") as f:
    summary_rows = list(csv.DictReader(f))
print("summary.csv columns:", ", ".join(list(summary_rows[0])[:8]), "...")

# %%
estimates = {}
for row in summary_rows:
    if row["status"] == "done":
        estimates[row["scan"]] = gm.read_markers(WORK / "batch" / f"{row['scan']}.json")
with open(result.errors, newline="") as f:
    failures = list(csv.DictReader(f))
print(f"{len(estimates)} estimates read back; failures: {failures or 'none'}")

# %% [markdown]
# ### The same code on a Dask cluster
#
# `scheduler="local"` starts a Dask `LocalCluster` on this machine;
# `scheduler="tcp://HOST:8786"` uses a running cluster (`dask scheduler` on one
# machine, `dask worker tcp://HOST:8786 --nworkers 4 --nthreads 1` on each of
# the others). The workers read the scans and write the results themselves,
# so they must see the input and output folders at the same paths (a shared
# file system). Nothing else changes — and because each scan's seed comes from
# its name, the marker files are the same bytes as the process pool's.
# Dask comes with `pip install 'geomark[dask]'`.

# %%
SCHEDULER = "local"  # or "tcp://HOST:8786" for a running cluster
if importlib.util.find_spec("distributed") is None:
    print("Dask is not installed here: pip install 'geomark[dask]' to run this cell's batch")
else:
    few = [WORK / "scans" / f"{stem}.ply" for stem in list(bodies)[:4]]
    on_dask = run_batch(few, WORK / "batch_dask", workers=2, seed=SEED, scheduler=SCHEDULER)
    same = all(
        (WORK / "batch_dask" / f"{p.stem}.json").read_bytes()
        == (WORK / "batch" / f"{p.stem}.json").read_bytes()
        for p in few
    )
    print(f"Dask: {on_dask.done} done in {on_dask.seconds:.1f} s; same marker files: {same}")

# %% [markdown]
# ## 3 · The error table
#
# `gm.evaluate.error_table` compares each estimate with its truth: 3-D
# distances (mm) per marker, the coronal-plane distance the thesis' 2-D method
# sees, and the signed bias along the body's left / back / up axes — a bias is
# the first thing to look for. The thesis' Table 9 column is its SOM on real
# CAESAR scans: different data, for scale only.

# %%
stems = list(estimates)
table = gm.evaluate.error_table(
    [estimates[s] for s in stems], [truths[s] for s in stems], groups=[genders[s] for s in stems]
)
display(Markdown(gm.evaluate.format_error_table(table, title=f"all {len(stems)} bodies")))
for gender in ("female", "male"):
    rows = [r for r in table["rows"] if r["group"] == gender and r["name"] == "all"]
    print(f"{gender}: mean {rows[0]['mean']:.1f} mm over {rows[0]['n']} markers")

# %%
viz.plot_error_histograms(table["errors"], title="marker errors, procedural population")

# %% [markdown]
# Every gross error should carry a flag: `flag_summary` counts the markers more
# than 50 mm (and 100 mm) off and the share of them flagged, against the share
# of good markers (within 25 mm) flagged — false alarms.

# %%
flags = gm.evaluate.flag_summary([estimates[s] for s in stems], table["errors"])
print(flags)

# %% [markdown]
# ## 4 · Monte-Carlo spread (thesis §4.2)
#
# The thesis ran its estimator ten times per subject with new SOM seeds and
# studied the spread of the markers. `monte_carlo(scan, runs=...)` does the
# same; geomark's default rules read the medial axis, not the SOM, so reseeding
# changes nothing; `source="auto"` notices and resamples the scan's points
# instead (a bootstrap; the result's `source` says which it used). Here 3
# runs per body (the thesis used 10); the means feed cases III and IV below.

# %%
RUNS = 3
start = time.perf_counter()
# "bootstrap" at once: "auto" would first try two reseeded runs and find them equal
carlo = {s: monte_carlo(bodies[s].points, runs=RUNS, rng=SEED, source="bootstrap") for s in stems}
spread = np.array([mc.spread for mc in carlo.values()])  # (subjects, 13), mm
print(f"{len(carlo)} × {RUNS} runs in {time.perf_counter() - start:.1f} s, "
      f"source: {sorted({mc.source for mc in carlo.values()})}")  # fmt: skip
lines = ["| marker | median spread (mm) | max spread (mm) |", "|---|---:|---:|"]
for name, column in zip(gm.MARKER_NAMES, spread.T):
    lines.append(f"| {name} | {np.median(column):.1f} | {np.max(column):.1f} |")
display(Markdown("\n".join(lines)))

# %% [markdown]
# ## 5 · Gender from segment lengths: cases I–IV (thesis Tables 10–13)
#
# The 12 features are segment lengths between markers (thesis Table 3). LDA
# (and other classifiers, `gm.classify.CLASSIFIERS`) is cross-validated in the
# thesis' four cases: **I** truth → truth, **II** trained on truth, tested on
# estimates, **III** Monte-Carlo means → means, **IV** trained on means, tested
# on single estimates; "estimates" trains and tests on estimates alone. The
# ANSUR II ceiling is the same protocol on the 6,068 measured adults.

# %%
truth_features = gm.segment_features(
    [truths[s] for s in stems], statures=[bodies[s].stature for s in stems]
)
estimate_features = gm.segment_features([estimates[s] for s in stems])
mean_features = gm.segment_features(
    [carlo[s].mean_markers(frame=estimates[s].frame) for s in stems]
)
male = np.array([genders[s] == "male" for s in stems])
folds = 5
lines = [
    "| classifier | case | n | resubstitution | k-fold | test |",
    "|---|---|---:|---:|---:|---:|",
]
for classifier in ("lda", "logistic"):
    cases = gm.classify.thesis_cases(
        truth_features, estimate_features, male, means=mean_features,
        classifier=classifier, cv=folds, rng=SEED,
    )  # fmt: skip
    for row in cases:
        cells = [row.get(k) for k in ("resubstitution", "kfold", "test")]
        shown = " | ".join("" if v is None else f"{v:.1%}" for v in cells)
        lines.append(f"| {classifier} | {row['case']} | {row['n']} | {shown} |")
    ceiling = gm.classify.ansur_ceiling(classifier=classifier, cv=folds, rng=SEED)
    lines.append(f"| {classifier} | ANSUR II | {ceiling['n']} | {ceiling['resubstitution']:.1%} "
                 f"| {ceiling['kfold']:.1%} | |")  # fmt: skip
display(Markdown("\n".join(lines)))
thesis = gm.classify.THESIS_ACCURACY
print("thesis (LDA, CAESAR):", {case: next(iter(v.values())) for case, v in thesis.items()})

# %% [markdown]
# With 24 bodies the accuracies move by several points from one seed to the
# next; the thesis had 3,825 subjects. For the full experiment on a realistic
# population — every table of chapter 4, Mahalanobis figures and a report —
# use `geomark.experiment` (`run_experiment`, `summarise`, `write_report`) on a
# `geomark synth` folder.
#
# ## Try
#
# - `N_PER_GENDER = 50` and `RUNS = 10` (the thesis' runs), with more time;
# - `method="maier2011"` in `run_batch` and `monte_carlo`: the thesis' method,
#   larger errors and a real seed-to-seed spread;
# - `make_body(..., noise=2.0, outliers=0.01, platform=True)`: a noisier scan.

# %% [markdown]
# The files this notebook wrote are removed last (drop this cell to keep them):

# %%
shutil.rmtree(WORK)
