"""Synthetic subjects end to end: person → fitted body → pose → landmarks →
truth markers → scan → files.

Per subject three files share a stem: ``<stem>.ply`` (binary float32 scan),
``<stem>.lnd`` (CAESAR landmarks) and ``<stem>.json`` (truth markers, rig
joints, landmarks, gender, site, ANSUR subject, shape parameters, fit
residuals, pose, scanner settings, seed). Scan, landmarks and markers share
one frame: the CAESAR frame in mm with the floor at z = 0, or at
z = −platform_offset when the site's platform offset is applied.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from ..ansur import FIT_MEASURES
from ..errors import InputError
from ..markers import to_jsonable
from . import yardstick
from .body import LOCAL_RANGE, RIG_JOINTS, Pose, make_body, one_torch_thread, sample_pose
from .landmarks import landmark_names, landmark_vertices
from .population import SITES, draw_person, fit_bodies
from .scanner import scan_body


@dataclasses.dataclass
class Subject:
    """One synthetic subject (no scan yet).

    Attributes
    ----------
    subject_id : str
    site : str
    male : bool
    ansur_subject_id : int
    target : dict of str to float
        The ANSUR person's measures the body was fitted to.
    residuals : dict of str to float
        Fitted body minus target, mm (kg for mass).
    phenotype, local_changes : dict of str to float
    pose : Pose
    body : Body
        Posed mesh, mm, floor at z = 0.
    landmarks : dict of str to (3,) float
        CAESAR landmarks, mm.
    seed : dict
        ``entropy`` and ``spawn_key`` of the numpy SeedSequence that made it.
    heavy : float
        How much heavier than the fitted person the body was made (0 to 1,
        see :func:`make_subject`); ``target`` and ``residuals`` are those of
        the fit before it.
    extra : dict
        Population-specific records (shape jitter, girths, hand–thigh gap)
        written to the JSON under ``"yardstick"``; empty for the default.
    """

    subject_id: str
    site: str
    male: bool
    ansur_subject_id: int
    target: dict
    residuals: dict
    phenotype: dict
    local_changes: dict
    pose: Pose
    body: object
    landmarks: dict
    seed: dict
    heavy: float = 0.0
    extra: dict = dataclasses.field(default_factory=dict)

    def truth(self, *, offset=0.0):
        """The 13 truth markers (geomark.truth, as for real CAESAR data)."""
        from ..truth import truth_markers

        shift = np.array([0.0, 0.0, offset])
        ms = truth_markers({k: v - shift for k, v in self.landmarks.items()}, scan=self.subject_id)
        ms.frame = {"floor": -float(offset), "stature": float(self.body.stature)}
        return ms


def make_subject(
    rng,
    *,
    site=None,
    male=None,
    subject_id="",
    fit_steps=30,
    ansur=None,
    pose_range="caesar",
    heavy=0.0,
    shape=None,
):
    """Make one synthetic subject.

    Parameters
    ----------
    rng : int, numpy.random.SeedSequence or numpy.random.Generator
        Everything about the subject follows from it.
    site : str, optional
        A key of :data:`geomark.synth.population.SITES`; drawn when None.
    male : bool, optional
        Force the gender; by default drawn with the site's gender mix.
    subject_id : str, optional
    fit_steps : int
        Levenberg–Marquardt iterations of the body fit.
    ansur : Ansur, optional
    pose_range : {"caesar", "wide", "wider"}
        See :func:`geomark.synth.body.sample_pose`; the default is the CAESAR
        pose, the others add raised arms, bent elbows, legs together, a
        tilted head, ... (the same rng gives the same person either way).
    heavy : float
        0 (default) is the fitted person; up to 1 makes the same skeleton
        heavier: anny's weight up by ``0.4 * heavy`` and a belly (waist, hip
        and trunk depth blend shapes up by up to 1.0, 0.5 and 0.8), as in
        the heavy subjects whose arms touch the torso. Landmarks, and so the
        truth, follow the changed body.
    shape : PopulationSpec, optional
        Shape beyond the fit (:mod:`geomark.synth.yardstick`): muscle and
        weight jitter, then waist, hip and trunk-depth changes matching the
        ANSUR person's waist, buttock and chest circumferences; also records
        each hand's gap to its thigh. Drawn from a third child of the seed,
        so the person and pose are those of ``shape=None``.

    Returns
    -------
    Subject
    """
    seq = rng if isinstance(rng, np.random.SeedSequence) else None
    if seq is None and not isinstance(rng, np.random.Generator):
        seq = np.random.SeedSequence(rng)
    if seq is not None:
        person_seq, pose_seq = seq.spawn(2)
        person_rng, pose_rng = np.random.default_rng(person_seq), np.random.default_rng(pose_seq)
        seed = {"entropy": str(seq.entropy), "spawn_key": list(seq.spawn_key)}
        shape_rng = np.random.default_rng(seq.spawn(1)[0]) if shape is not None else None
    else:
        person_rng = pose_rng = shape_rng = rng
        seed = {"entropy": None, "spawn_key": []}
    person = draw_person(person_rng, site=site, male=male, ansur=ansur)
    if not 0.0 <= heavy <= 1.0:
        raise InputError(f"expected heavy in [0, 1], got {heavy!r}")
    pose = sample_pose(pose_rng, pose_range)
    with one_torch_thread():
        fit = fit_bodies([person], steps=fit_steps)
        phenotype, local_changes = _heavier(fit.phenotype[0], fit.local_changes[0], heavy)
        extra = {}
        if shape is not None:
            phenotype, local_changes, extra = _reshape(
                phenotype, local_changes, person, shape, shape_rng
            )
        body = make_body(phenotype, local_changes, pose)
        if pose.touch:
            pose, body = _touch_thighs(phenotype, local_changes, pose, body)
        pose, body = _clear_of_body(phenotype, local_changes, pose, body)
    if shape is not None:
        extra["hand_thigh_gap"] = list(yardstick.hand_thigh_gap(body))
        extra["forearm_depth"] = list(yardstick.forearm_depth(body))
    landmarks = {name: body.vertices[i].copy() for name, i in landmark_vertices().items()}
    return Subject(
        subject_id=subject_id or f"synth_{person.site}_{person.subject_id}",
        site=person.site,
        male=person.male,
        ansur_subject_id=person.subject_id,
        target=dict(zip(FIT_MEASURES, map(float, fit.target[0]))),
        residuals=dict(zip(FIT_MEASURES, map(float, fit.residuals[0]))),
        phenotype=phenotype,
        local_changes=local_changes,
        pose=pose,
        body=body,
        landmarks=landmarks,
        seed=seed,
        heavy=float(heavy),
        extra=extra,
    )


def make_scan(subject, *, scanner="wb4", rng=None, drop=(), apply_offset=False, **settings):
    """Scan a subject with its site's scanner settings.

    Parameters
    ----------
    subject : Subject
    scanner : {"wb4", "flash"}
    rng : int or numpy.random.Generator, optional
    drop : sequence of str
        Rig joints (:data:`geomark.synth.body.RIG_JOINTS` names) around which
        the scan loses its points (radius 110 mm): missing data.
    apply_offset : bool
        Apply the site's platform offset (thesis Table 8) to the scan.
    **settings
        Scanner setting overrides (:mod:`geomark.synth.scanner`).

    Returns
    -------
    ScanResult
    """
    site = dict(SITES[subject.site]["scanner"])
    offset = site.pop("platform_offset")
    if scanner == "flash":
        site = {"noise": 5.0 * site["noise"], "dropout": site["dropout"]}
    unknown = [name for name in drop if name not in RIG_JOINTS]
    if unknown:
        raise InputError(f"expected joints to drop from {sorted(RIG_JOINTS)}, got {unknown}")
    regions = [(subject.body.joints[name], 110.0) for name in drop]
    config = {**site, **settings}
    if apply_offset:
        config["platform_offset"] = offset
    return scan_body(
        subject.body.vertices,
        subject.body.faces,
        scanner=scanner,
        rng=rng,
        drop_regions=regions,
        **config,
    )


def write_subject(subject, scan, out_dir, *, stem=None):
    """Write ``<stem>.ply``, ``<stem>.lnd`` and ``<stem>.json``.

    Returns
    -------
    dict
        ``{"ply": Path, "lnd": Path, "json": Path}``.
    """
    from ..io import Landmarks, write_landmarks, write_ply

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = stem or subject.subject_id
    offset = float(scan.settings.get("platform_offset") or 0.0)
    shift = np.array([0.0, 0.0, offset])
    landmarks = {name: subject.landmarks[name] - shift for name in landmark_names()}
    paths = {
        "ply": out_dir / f"{stem}.ply",
        "lnd": out_dir / f"{stem}.lnd",
        "json": out_dir / f"{stem}.json",
    }
    write_ply(paths["ply"], scan.points, binary=True)
    write_landmarks(paths["lnd"], Landmarks(landmarks, subject_id=subject.subject_id))
    truth = subject.truth(offset=offset)
    truth.scan = paths["ply"].name
    record = {
        "subject_id": subject.subject_id,
        "units": "mm",
        "frame": {"up": [0.0, 0.0, 1.0], "floor": -offset, "system": "CAESAR"},
        "gender": "male" if subject.male else "female",
        "site": subject.site,
        "ansur_subject_id": subject.ansur_subject_id,
        "ansur_measures": subject.target,
        "fit_residuals": subject.residuals,
        "stature": subject.body.stature,
        "phenotype": subject.phenotype,
        "local_changes": subject.local_changes,
        "pose": subject.pose.to_dict(),
        "scanner": to_jsonable(scan.settings),
        "n_points": int(len(scan.points)),
        "seed": subject.seed,
        "truth": truth.to_dict(),
        "rig_joints": {k: (subject.body.joints[k] - shift).tolist() for k in RIG_JOINTS},
        "landmarks": {k: v.tolist() for k, v in landmarks.items()},
    }
    if subject.heavy:
        # only when set, so default subjects' records stay as they were
        record["heavy"] = subject.heavy
    if subject.extra:
        record["yardstick"] = to_jsonable(subject.extra)
    paths["json"].write_text(json.dumps(record, indent=1))
    return paths


def generate_population(
    n, out_dir, *, seed=None, site=None, scanner=None, n_jobs=1, progress=True, population="caesar"
):
    """Make, scan and write ``n`` synthetic subjects.

    Parameters
    ----------
    n : int
    out_dir : str or Path
    seed : int, optional
        Subject ``i`` depends only on ``seed`` and ``i``, so the output is the
        same for any ``n_jobs``; default the population's base seed (0 for
        ``"caesar"``).
    site : str, optional
        One site for all; by default each subject's site is drawn with the
        CAESAR site sizes.
    scanner : {"wb4", "flash"}, optional
        One scanner for all; by default each subject's is drawn from the
        population's scanner mix ("caesar": wb4).
    n_jobs : int
        Worker processes.
    progress : bool
        Show a progress bar (tqdm).
    population : str
        A name of :data:`geomark.synth.yardstick.POPULATIONS`: pose span,
        shapes and scanner mix. ``"caesar"`` (default) writes exactly what
        ``generate_population`` always wrote.

    Returns
    -------
    list of dict
        Per subject ``{"ply", "lnd", "json"}`` paths, in subject order.
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"expected a positive number of subjects, got {n!r}")
    if site is not None and site not in SITES:
        raise InputError(f"expected a site from {sorted(SITES)}, got {site!r}")
    if scanner not in (None, "wb4", "flash"):
        raise InputError(f"expected scanner 'wb4' or 'flash', got {scanner!r}")
    spec = yardstick.population_spec(population)
    seed = spec.seed if seed is None else seed
    jobs = [(i, seed, site, scanner, str(out_dir), spec.name) for i in range(int(n))]
    bar = None
    if progress:
        from ..errors import require

        bar = require("tqdm", "synth").tqdm(total=len(jobs), desc="synth", unit="subject")
    results = [None] * len(jobs)
    if n_jobs == 1:
        for job in jobs:
            results[job[0]] = _one(job)
            if bar is not None:
                bar.update()
    else:
        import concurrent.futures
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(
            max_workers=int(n_jobs), mp_context=context, initializer=_worker_init
        ) as pool:
            futures = {pool.submit(_one, job): job[0] for job in jobs}
            for future in concurrent.futures.as_completed(futures):
                results[futures[future]] = future.result()
                if bar is not None:
                    bar.update()
    if bar is not None:
        bar.close()
    return results


def make_samples(out_dir, *, seed=0):
    """The shipped ``data_samples/``: 3 men and 3 women, one per site and
    gender; subject 2 has the platform in view and its site's offset applied,
    subject 4 has lost its left hand and forearm (missing data).

    Returns
    -------
    list of dict
        Paths as :func:`generate_population`.
    """
    plan = [
        ("north_america", True, {}),
        ("north_america", False, {}),
        ("italy", True, {"platform": True, "apply_offset": True}),
        ("italy", False, {}),
        ("netherlands", True, {"drop": ("left_wrist",)}),
        ("netherlands", False, {}),
    ]
    root = np.random.SeedSequence(seed)
    out = []
    for i, (site, male, options) in enumerate(plan):
        subject_seq, scan_seq = root.spawn(2)
        subject = make_subject(subject_seq, site=site, male=male, subject_id=f"subject_{i:03d}")
        scan = make_scan(subject, rng=np.random.default_rng(scan_seq), **options)
        out.append(write_subject(subject, scan, out_dir, stem=f"subject_{i:03d}"))
    return out


#: What ``heavy=1`` adds to a fitted body (:func:`make_subject`): anny's
#: weight phenotype, and local changes that put the extra mass on the belly,
#: hips and trunk depth, where it comes with age and weight.
HEAVY_CHANGES = {
    "weight": 0.4,
    "measure-waist-circ-incr": 1.0,
    "measure-hips-circ-incr": 0.5,
    "torso-scale-depth-incr": 0.8,
}


def _heavier(phenotype, local_changes, heavy):
    """Phenotype and local changes with ``heavy`` times :data:`HEAVY_CHANGES` added."""
    phenotype, local_changes = dict(phenotype), dict(local_changes)
    if heavy:
        for name, step in HEAVY_CHANGES.items():
            if name in phenotype:
                phenotype[name] = min(1.0, phenotype[name] + heavy * step)
            else:
                local_changes[name] = min(LOCAL_RANGE, local_changes[name] + heavy * step)
    return phenotype, local_changes


#: A hand touches its thigh when no forearm or hand vertex is farther than
#: this from the thigh's surface vertices, mm (the mesh's vertex spacing).
TOUCH_GAP = 5.0


def _touch_thighs(phenotype, local_changes, pose, body):
    """Lower hanging arms 1.5° at a time (to −3° at most) until the hands meet the thighs."""
    abduction = np.array(pose.arm_abduction)
    for _ in range(12):
        gap = np.array(yardstick.hand_thigh_gap(body))
        lower = (gap > TOUCH_GAP) & (abduction > -3.0)
        if not lower.any():
            break
        abduction = np.where(lower, abduction - 1.5, abduction)
        pose = dataclasses.replace(pose, arm_abduction=tuple(float(v) for v in abduction))
        body = make_body(phenotype, local_changes, pose)
    return pose, body


#: A forearm or hand may lie this far inside the body, mm: a real hand
#: pressed on a thigh or a belly sinks into the soft tissue a few mm (and the
#: mesh's vertex spacing is about this); one deeper would be hidden inside,
#: as no scan shows it.
PRESS_DEPTH = 5.0


def _clear_of_body(phenotype, local_changes, pose, body):
    """Raise each arm whose forearm or hand lies more than
    :data:`PRESS_DEPTH` inside the body
    (:func:`geomark.synth.yardstick.forearm_depth`) to the least abduction,
    within 0.1°, at which it does not: a hand hung against a thigh then
    rests on it. The search goes up in 2° steps and stops at the first of
    them 15° or more higher (16°): a forearm bent into a big belly is not
    cleared by raising the arm."""

    def too_deep(body):
        return np.array(yardstick.forearm_depth(body)) > PRESS_DEPTH

    def posed(abduction):
        moved = dataclasses.replace(pose, arm_abduction=tuple(float(v) for v in abduction))
        return moved, make_body(phenotype, local_changes, moved)

    deep = too_deep(body)
    if not deep.any():
        return pose, body
    # deep arms go up 2° at a time until clear, then halve the step
    low = np.array(pose.arm_abduction)
    high = low.copy()
    clear = ~deep
    for _ in range(8):
        high = np.where(clear, high, high + 2.0)
        clear = ~too_deep(posed(high)[1]) | (high >= low + 15.0)
        if clear.all():
            break
    low = np.where(deep, high - 2.0, low)
    while np.any(deep & (high - low > 0.1)):
        middle = np.where(deep, (low + high) / 2, high)
        still = too_deep(posed(middle)[1])
        low = np.where(deep & still, middle, low)
        high = np.where(deep & ~still, middle, high)
    return posed(high)


def _reshape(phenotype, local_changes, person, spec, rng):
    """Shape jitter and girth match of a population spec; returns the record too."""
    phenotype = yardstick.jitter_shape(phenotype, spec, rng)
    extra = {"population": spec.name, "muscle": phenotype["muscle"], "weight": phenotype["weight"]}
    if spec.match_girths:
        targets, heights = yardstick.person_girths(person.subject_id)
        local_changes, measured, before = yardstick.match_girths(
            phenotype, local_changes, targets, heights
        )
        extra["girths"] = measured
        extra["fitted_girths"] = before
        extra["ansur_girths"] = targets
    return phenotype, local_changes, extra


def _one(job):
    index, seed, site, scanner, out_dir, population = job
    spec = yardstick.population_spec(population)
    seq = np.random.SeedSequence(seed, spawn_key=(index,))
    subject_seq, scan_seq = seq.spawn(2)
    if spec.default:
        # the original population: exactly the original draws
        subject = make_subject(subject_seq, site=site, subject_id=f"synth_{index:05d}")
        scanner = scanner or spec.scanners[0][0]
    else:
        subject = make_subject(
            subject_seq,
            site=site,
            subject_id=f"synth_{index:05d}",
            pose_range=spec.pose_range,
            shape=spec,
        )
        drawn = yardstick.draw_scanner(spec, np.random.default_rng(seq.spawn(1)[0]))
        scanner = scanner or drawn
    scan = make_scan(subject, scanner=scanner, rng=np.random.default_rng(scan_seq))
    return write_subject(subject, scan, out_dir)


def _worker_init():
    # One torch thread per worker process: the workers are the parallelism.
    import torch

    torch.set_num_threads(1)
