"""Do gross marker errors carry a flag? Plausibility flags on synthetic scans with truth.

Two populations of geomark.synth subjects, each scanned twice (clean, and
degraded: 3 mm range noise, 1 % outliers, the distal part of one forearm and
its hand removed):

- ``tune`` (seed 7): a third in the CAESAR pose, two thirds drawn with
  ``pose_range="wide"`` (raised arms, bent elbows, legs together, shrugged
  shoulders, a tilted or turned head, a lean, each with probability 1/2); 30 %
  made heavy. The thresholds of :mod:`geomark.plausibility` were tuned on it.
- ``report`` (seed 8): the same mix drawn with ``pose_range="wider"``;
  never used for tuning.

For every scan, ``geomark.estimate_markers(scan, rng=0)`` gives markers and
its own flags; :func:`geomark.plausibility.plausibility_flags` adds the
anatomical ones (markers in the CAESAR frame, the prepared body points).
Reported per population: markers more than 50 mm off and the share that
carry any flag (aim >= 90 %), markers more than 100 mm off with none, markers
less than 25 mm off that carry a flag (aim <= 5 %), and per rule how often it
fires and how often the marker it flags is more than 50 mm off. Scans the
estimator refuses (NotAHumanScanError) are counted separately: a refusal is
not a silent error.

Subjects, scans and estimates are cached in ``--cache`` (default
/tmp/bench_flags): a first run builds ~6 s per subject, reruns only apply the
flags (``--fresh`` re-runs the estimates, e.g. after a change to the
estimator).

Run: ``.venv/bin/python benchmarks/bench_flags.py [--tune-n 60] [--report-n 100]
[--cache DIR] [--jobs 1] [--fresh] [--out FILE.md]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from geomark.markers import MARKER_NAMES
from geomark.plausibility import plausibility_flags, to_caesar

#: Populations: seed, the perturbed poses' range, default size.
POPULATIONS = {"tune": (7, "wide", 60), "report": (8, "wider", 100)}
#: Share of subjects made heavy (``heavy`` uniform in 0.5-1), and of those in
#: the CAESAR pose.
HEAVY_SHARE, CAESAR_SHARE = 0.3, 1 / 3
#: Degraded scans: range noise (mm), outlier share, removed forearm end.
DEGRADED_NOISE, OUTLIER_SHARE = 3.0, 0.01
#: Error classes (mm).
GROSS, BAD, GOOD = 100.0, 50.0, 25.0


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tune-n", type=int, default=POPULATIONS["tune"][2])
    parser.add_argument("--report-n", type=int, default=POPULATIONS["report"][2])
    parser.add_argument("--cache", default="/tmp/bench_flags")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--fresh", action="store_true", help="re-run the cached estimates")
    parser.add_argument("--only", choices=sorted(POPULATIONS), help="one population only")
    parser.add_argument("--out", help="also write the report as markdown here")
    args = parser.parse_args(argv)
    cache = Path(args.cache)
    sizes = {"tune": args.tune_n, "report": args.report_n}
    lines = []
    for name in [args.only] if args.only else list(POPULATIONS):
        start = time.perf_counter()
        records = population(name, sizes[name], cache, jobs=args.jobs, fresh=args.fresh)
        lines += report(name, records, time.perf_counter() - start)
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


def population(name, n, cache, *, jobs=1, fresh=False):
    """Estimates (cached) of a population's scans, with the plausibility flags applied."""
    seed, pose_range, _ = POPULATIONS[name]
    jobs_list = [(name, seed, pose_range, i, str(cache), fresh) for i in range(n)]
    if jobs == 1:
        paths = [_build(job) for job in jobs_list]
    else:
        import concurrent.futures
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            paths = list(pool.map(_build, jobs_list))
    records = []
    for path in paths:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            for kind in ("clean", "degraded"):
                if f"{kind}_markers" not in data:
                    records.append({"refused": True, "kind": kind, **meta})
                    continue
                markers = data[f"{kind}_markers"]
                points = data[f"{kind}_points"].astype(np.float64)
                stature = float(data[f"{kind}_stature"])
                ours = plausibility_flags(markers, stature=stature, points=points)
                theirs = json.loads(str(data[f"{kind}_flags"]))
                records.append(
                    {
                        "refused": False,
                        "kind": kind,
                        "error": data[f"{kind}_error"],
                        # the estimator's own flags (once it applies the
                        # plausibility rules itself, without theirs)
                        "theirs": [
                            [f for f in theirs[m] if not f.startswith("implausible:")]
                            for m in MARKER_NAMES
                        ],
                        "ours": [ours[m] for m in MARKER_NAMES],
                        **meta,
                    }
                )
    return records


def report(name, records, seconds):
    """Markdown lines summarising one population."""
    done = [r for r in records if not r["refused"]]
    refused = len(records) - len(done)
    error = np.concatenate([r["error"] for r in done])
    ours = [f for r in done for f in r["ours"]]
    theirs = [f for r in done for f in r["theirs"]]
    flagged = np.array([bool(a or b) for a, b in zip(ours, theirs)])
    flagged_ours = np.array([bool(a) for a in ours])
    flagged_theirs = np.array([bool(b) for b in theirs])
    bad, gross, good = error > BAD, error > GROSS, error < GOOD
    seed, pose_range, _ = POPULATIONS[name]
    lines = [
        f"## {name} (seed {seed}, poses {pose_range!r}): {len(records) // 2} subjects, "
        f"{len(done)} scans estimated, {refused} refused, {seconds:.0f} s",
        "",
        "| | markers | any flag | estimator's flags | plausibility flags |",
        "|---|---:|---:|---:|---:|",
    ]
    for label, mask in (
        (f"> {BAD:.0f} mm off", bad),
        (f"> {GROSS:.0f} mm off", gross),
        (f"< {GOOD:.0f} mm off", good),
        ("all", np.ones_like(bad)),
    ):
        lines.append(
            f"| {label} | {mask.sum()} | {_share(flagged, mask)} | "
            f"{_share(flagged_theirs, mask)} | {_share(flagged_ours, mask)} |"
        )
    lines += [
        "",
        f"> {GROSS:.0f} mm off without any flag: {int((gross & ~flagged).sum())}; "
        f"> {BAD:.0f} mm off without any flag: {int((bad & ~flagged).sum())}",
        "",
        "| rule | fires | > 50 mm off | 25-50 mm | < 25 mm |",
        "|---|---:|---:|---:|---:|",
    ]
    rules = sorted({flag for f in ours for flag in f})
    for rule in rules:
        fired = np.array([rule in f for f in ours])
        mid = ~bad & ~good
        lines.append(
            f"| {rule} | {fired.sum()} | {(fired & bad).sum()} | {(fired & mid).sum()} | "
            f"{(fired & good).sum()} |"
        )
    lines += [
        "",
        "| scans | > 50 mm off | flagged | < 25 mm off | flagged |",
        "|---|---:|---:|---:|---:|",
    ]
    per_scan = np.repeat(np.arange(len(done)), len(MARKER_NAMES))
    for label, keep in (
        ("CAESAR pose", lambda r: r["pose_range"] == "caesar"),
        ("perturbed pose", lambda r: r["pose_range"] != "caesar"),
        ("heavy", lambda r: r["heavy"] > 0),
        ("clean scan", lambda r: r["kind"] == "clean"),
        ("degraded scan", lambda r: r["kind"] == "degraded"),
    ):
        chosen = np.isin(per_scan, [i for i, r in enumerate(done) if keep(r)])
        lines.append(
            f"| {label} | {(bad & chosen).sum()} | {_share(flagged, bad & chosen)} | "
            f"{(good & chosen).sum()} | {_share(flagged, good & chosen)} |"
        )
    by_marker = ["", "| marker | > 50 mm off | flagged |", "|---|---:|---:|"]
    names = np.tile(MARKER_NAMES, len(done))
    for marker in MARKER_NAMES:
        mask = bad & (names == marker)
        by_marker.append(f"| {marker} | {mask.sum()} | {_share(flagged, mask)} |")
    return lines + by_marker + [""]


def subject_plan(seed, index, pose_range):
    """(pose_range, heavy, forearm side) of subject ``index``: a function of the seed only."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index, 1)))
    caesar = rng.random() < CAESAR_SHARE
    heavy = float(rng.uniform(0.5, 1.0)) if rng.random() < HEAVY_SHARE else 0.0
    side = "left" if rng.random() < 0.5 else "right"
    return ("caesar" if caesar else pose_range), heavy, side


def _build(job):
    """Make, scan and estimate one subject; cached as ``<cache>/<name>_<i>.npz``."""
    name, seed, pose_range, index, cache, fresh = job
    cache = Path(cache)
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"{name}_{index:04d}.npz"
    scans_path = cache / f"{name}_{index:04d}_scans.npz"
    if path.exists() and not fresh:
        return path
    if not scans_path.exists():
        _make_scans(seed, pose_range, index, scans_path)
    with np.load(scans_path, allow_pickle=False) as data:
        saved = {key: data[key] for key in data.files}
    out = {"meta": saved["meta"]}
    truth = saved["truth"]
    for kind in ("clean", "degraded"):
        result = _estimate(saved[f"{kind}_scan"].astype(np.float64), truth)
        if result is None:
            continue
        markers, flags, caesar, points, stature, truth_caesar = result
        out[f"{kind}_markers"] = caesar
        out[f"{kind}_truth"] = truth_caesar
        out[f"{kind}_error"] = np.linalg.norm(markers - truth, axis=1)
        out[f"{kind}_flags"] = json.dumps(flags)
        # every second prepared point: ample for the rules' slices, half the disk
        out[f"{kind}_points"] = points[::2].astype(np.float32)
        out[f"{kind}_stature"] = stature
    np.savez_compressed(path, **out)
    return path


def _make_scans(seed, pose_range, index, path):
    import geomark.synth as synth

    subject_pose, heavy, side = subject_plan(seed, index, pose_range)
    subject_seq, scan_seq, degrade_seq = np.random.SeedSequence(seed, spawn_key=(index,)).spawn(3)
    subject = synth.make_subject(
        subject_seq, subject_id=f"flags_{seed}_{index:04d}", pose_range=subject_pose, heavy=heavy
    )
    clean = synth.make_scan(subject, rng=np.random.default_rng(scan_seq)).points
    rng = np.random.default_rng(degrade_seq)
    degraded = synth.make_scan(
        subject, rng=rng, noise=DEGRADED_NOISE, drop=(f"{side}_wrist",)
    ).points
    # outliers: uniform in the body's box grown by 100 mm
    lo, hi = degraded.min(0) - 100.0, degraded.max(0) + 100.0
    extra = rng.uniform(lo, hi, (int(OUTLIER_SHARE * len(degraded)), 3))
    degraded = np.concatenate([degraded, extra])
    meta = {
        "subject": subject.subject_id,
        "pose_range": subject_pose,
        "heavy": heavy,
        "pose": subject.pose.to_dict(),
        "stature": subject.body.stature,
    }
    np.savez_compressed(
        path,
        meta=json.dumps(meta),
        truth=subject.truth().to_array(),
        clean_scan=clean.astype(np.float32),
        degraded_scan=degraded.astype(np.float32),
    )


def _estimate(points, truth):
    """(markers, flags, CAESAR markers, prepared points, stature, CAESAR truth),
    or None when refused.

    The one place that knows what the estimator returns beyond the MarkerSet.
    """
    import dataclasses

    from geomark.errors import NotAHumanScanError
    from geomark.estimate import estimate_markers

    try:
        ms, stages = estimate_markers(points, rng=0, return_stages=True)
    except NotAHumanScanError:
        return None
    truth_caesar = to_caesar(dataclasses.replace(ms, markers=dict(zip(MARKER_NAMES, truth))))
    prepared = stages.prepared
    return ms.to_array(), ms.flags, to_caesar(ms), prepared.points, prepared.stature, truth_caesar


def _share(flags, mask):
    if not mask.any():
        return "-"
    return f"{100.0 * flags[mask].mean():.0f} %"


if __name__ == "__main__":
    main()
