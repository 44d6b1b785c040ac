"""Named synthetic populations for the yardstick, body girths and scan degradation.

A :class:`PopulationSpec` fixes what a population's subjects look like: the
pose span (:data:`geomark.synth.body.SPAN_RANGES`), the body shapes beyond
the fitted lengths, the scanner mix and the base seed.
:data:`POPULATIONS` holds three: ``"caesar"`` (the coached CAESAR pose,
straight arms, fitted shapes, four-head scanner: the default of
:func:`geomark.synth.generate_population`, unchanged), ``"tune"`` (the spans
held-out real scans show) and ``"report"`` (another seed, every span wider),
so methods tuned on one are reported on the other.

Shapes: the fitted body (lengths, breadths and mass of an ANSUR II person)
gets its muscle and weight jittered, then anny's waist, hip-girth and
trunk-depth local changes are solved so that the waist, buttock and chest
circumferences measured on the mesh, at the person's own ANSUR heights
(omphalion, buttock, chest), are that person's ANSUR II circumferences: the
girth distributions follow ANSUR's for each stature and gender by
construction, and :func:`girths` measures them.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
from scipy.spatial import ConvexHull

from .._validation import check_rng
from ..errors import InputError

#: ANSUR II circumference -> (its height column, the anny local change that moves it).
GIRTHS = {
    "waistcircumference": ("waistheightomphalion", "measure-waist-circ-incr"),
    "buttockcircumference": ("buttockheight", "measure-hips-circ-incr"),
    "chestcircumference": ("chestheight", "torso-scale-depth-incr"),
}


@dataclasses.dataclass(frozen=True)
class PopulationSpec:
    """What a synthetic population's subjects look like.

    Attributes
    ----------
    name : str
    pose_range : str
        :func:`geomark.synth.body.sample_pose` range.
    scanners : tuple of (str, float)
        Scanner mix: each subject's scanner is drawn with these weights.
    seed : int
        Base seed: subject *i* of the population follows from it and *i*.
    muscle_sd, weight_sd : float
        SD of the jitter added to anny's fitted muscle and weight phenotypes
        (clipped to [0, 1]); 0 keeps the fitted body.
    match_girths : bool
        Solve waist, hip and trunk-depth changes so the mesh's waist, buttock
        and chest circumferences are the ANSUR person's (:func:`match_girths`).
    description : str
    """

    name: str
    pose_range: str
    scanners: tuple
    seed: int
    muscle_sd: float = 0.0
    weight_sd: float = 0.0
    match_girths: bool = False
    description: str = ""

    @property
    def default(self):
        """True for the original population (CAESAR pose, fitted shapes, one scanner)."""
        return (
            self.pose_range == "caesar"
            and not (self.muscle_sd or self.weight_sd or self.match_girths)
            and len(self.scanners) == 1
        )


#: The yardstick's populations (see the module docstring).
POPULATIONS = {
    "caesar": PopulationSpec(
        "caesar",
        "caesar",
        (("wb4", 1.0),),
        0,
        description="coached CAESAR pose, straight arms 15-35 deg, fitted shapes, wb4",
    ),
    "tune": PopulationSpec(
        "tune",
        "tune",
        (("wb4", 0.75), ("flash", 0.25)),
        1101,
        muscle_sd=0.15,
        weight_sd=0.1,
        match_girths=True,
        description="real-scan spans (issue 11), ANSUR girths, 3/4 wb4 + 1/4 flash",
    ),
    "report": PopulationSpec(
        "report",
        "report",
        (("wb4", 0.6), ("flash", 0.4)),
        2202,
        muscle_sd=0.2,
        weight_sd=0.15,
        match_girths=True,
        description="another seed, every pose span wider, ANSUR girths, 3/5 wb4 + 2/5 flash",
    ),
}


def population_spec(population):
    """The :class:`PopulationSpec` for a name of :data:`POPULATIONS` (or a spec)."""
    if isinstance(population, PopulationSpec):
        return population
    if population not in POPULATIONS:
        raise InputError(f"expected population from {sorted(POPULATIONS)}, got {population!r}")
    return POPULATIONS[population]


def draw_scanner(spec, rng):
    """A scanner name drawn from the spec's mix."""
    rng = check_rng(rng)
    names = [name for name, _ in spec.scanners]
    weights = np.array([w for _, w in spec.scanners], dtype=float)
    return names[int(rng.choice(len(names), p=weights / weights.sum()))]


def person_girths(ansur_subject_id, ansur=None):
    """The ANSUR person's circumferences and their heights, mm.

    Returns
    -------
    targets, heights : dict of str to float
        Keyed by the circumference names of :data:`GIRTHS`.
    """
    from ..ansur import load_ansur

    ansur = load_ansur() if ansur is None else ansur
    row = np.flatnonzero(ansur.subject_id == ansur_subject_id)
    if len(row) != 1:
        raise InputError(f"expected one ANSUR II subject {ansur_subject_id}, found {len(row)}")
    targets = {name: float(ansur.columns[name][row[0]]) for name in GIRTHS}
    heights = {name: float(ansur.columns[h][row[0]]) for name, (h, _) in GIRTHS.items()}
    return targets, heights


def girths(vertices, faces, heights, *, exclude=None):
    """Tape-measure circumferences of a mesh at given heights, mm.

    The mesh is cut by the horizontal plane at each height and the convex
    hull perimeter of the cut is taken (a tape bridges the hollows), leaving
    out the triangles of the ``exclude`` vertices (the arms).

    Parameters
    ----------
    vertices : (v, 3) float
        Floor at z = 0.
    faces : (f, 3) int
    heights : dict of str to float
    exclude : (v,) bool, optional

    Returns
    -------
    dict of str to float

    Examples
    --------
    A unit-radius cylinder of 64 sides measures about 2π:

    >>> t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    >>> ring = np.c_[np.cos(t), np.sin(t)]
    >>> v = np.r_[np.c_[ring, np.zeros(64)], np.c_[ring, np.ones(64)]]
    >>> f = np.array([[i, (i + 1) % 64, 64 + i] for i in range(64)])
    >>> round(girths(v, f, {"mid": 0.5})["mid"], 2)
    6.28
    """
    faces = np.asarray(faces)
    if exclude is not None:
        faces = faces[~np.asarray(exclude)[faces].any(axis=1)]
    edges = np.unique(np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
    a, b = vertices[edges[:, 0]], vertices[edges[:, 1]]
    out = {}
    for name, h in heights.items():
        cross = (a[:, 2] - h) * (b[:, 2] - h) < 0
        if cross.sum() < 3:
            raise InputError(f"expected the mesh to reach height {h:.0f} mm for {name}")
        t = (h - a[cross, 2]) / (b[cross, 2] - a[cross, 2])
        cut = a[cross, :2] + t[:, None] * (b[cross, :2] - a[cross, :2])
        hull = cut[ConvexHull(cut).vertices]
        out[name] = float(np.linalg.norm(hull - np.roll(hull, 1, axis=0), axis=1).sum())
    return out


def body_girths(phenotype, local_changes, heights):
    """Waist, buttock and chest circumferences of a body in the default pose, mm."""
    from .body import Pose, make_body

    body = make_body(phenotype, local_changes, Pose())
    return girths(body.vertices, body.faces, heights, exclude=arm_vertices())


def match_girths(phenotype, local_changes, targets, heights, *, iterations=3):
    """Local changes whose body has the target circumferences.

    Newton steps with a finite-difference Jacobian of the three local changes
    of :data:`GIRTHS`, clipped to anny's range.

    Returns
    -------
    local_changes : dict of str to float
    measured : dict of str to float
        The circumferences of the returned body.
    before : dict of str to float
        Those of the body given.

    Notes
    -----
    A person whose girths the model cannot reach within anny's range keeps
    a residual (the local changes then sit at ±LOCAL_RANGE).
    """
    from .body import LOCAL_RANGE

    names = list(GIRTHS)
    knobs = [GIRTHS[n][1] for n in names]
    local = dict(local_changes)
    goal = np.array([targets[n] for n in names])

    def measure(values):
        trial = local | dict(zip(knobs, np.clip(values, -LOCAL_RANGE, LOCAL_RANGE)))
        got = body_girths(phenotype, trial, heights)
        return np.array([got[n] for n in names])

    x = np.array([local[k] for k in knobs])
    now = before = measure(x)
    step = 0.2
    jac = np.column_stack([(measure(x + step * e) - now) / step for e in np.eye(len(x))])
    for _ in range(iterations):
        x = np.clip(x + np.linalg.lstsq(jac, goal - now, rcond=None)[0], -LOCAL_RANGE, LOCAL_RANGE)
        now = measure(x)
    local.update(zip(knobs, (float(v) for v in x)))
    return local, dict(zip(names, map(float, now))), dict(zip(names, map(float, before)))


def jitter_shape(phenotype, spec, rng):
    """Phenotype with the spec's muscle and weight jitter."""
    rng = check_rng(rng)
    out = dict(phenotype)
    for name, sd in (("muscle", spec.muscle_sd), ("weight", spec.weight_sd)):
        if sd:
            out[name] = float(np.clip(out[name] + rng.normal(0.0, sd), 0.0, 1.0))
    return out


@functools.cache
def _skinned_to(bones):
    """(v,) bool, read-only: the anny vertices skinned mostly to one of
    ``bones`` (a tuple of bone labels); the model is fixed, so it is cached."""
    from .body import body_model

    model = body_model()
    dominant = np.asarray(model.dense_vertex_bone_weights.argmax(dim=1))
    mask = np.isin(dominant, [model.bone_labels.index(b) for b in bones])
    mask.setflags(write=False)
    return mask


def _below(bone):
    """The vertices of ``bone`` and every bone under it (:func:`_skinned_to`)."""
    from .body import _subtrees, body_model

    return _skinned_to(tuple(_subtrees(body_model())[bone]))


def arm_vertices():
    """(v,) bool: the anny vertices skinned mostly to an arm (upper arm to fingertips)."""
    return _below("upperarm01.L") | _below("upperarm01.R")


def hand_thigh_gap(body):
    """(left, right) smallest distance from each hand and forearm to the thighs, mm.

    A few mm (the mesh's vertex spacing; a forearm pressed into the thigh is
    not told apart) means touching: a loop in the front silhouette.
    """
    from scipy.spatial import cKDTree

    out = []
    for side in "LR":
        fore = body.vertices[_below(f"lowerarm01.{side}")]
        thigh = body.vertices[_skinned_to((f"upperleg01.{side}", f"upperleg02.{side}"))]
        out.append(float(cKDTree(thigh).query(fore)[0].min()))
    return tuple(out)


def forearm_depth(body):
    """(left, right) how deep each forearm and hand lies inside the rest of the body, mm.

    anny's skin does not collide: a hand hung against a heavy thigh, or a
    forearm against a belly, passes into it, where no scanner would see it
    (a real hand rests on the skin, which gives a few mm). The depth is the
    greatest distance of a forearm or hand vertex behind the surface of the
    body's nearest vertex that is not an arm's (along that vertex's normal);
    0 when none is behind it.
    """
    import trimesh
    from scipy.spatial import cKDTree

    rest = ~arm_vertices()
    surface = body.vertices[rest]
    normals = trimesh.Trimesh(body.vertices, body.faces, process=False).vertex_normals[rest]
    tree = cKDTree(surface)
    out = []
    for side in "LR":
        points = body.vertices[_below(f"lowerarm01.{side}")]
        _, nearest = tree.query(points)
        behind = -np.einsum("ij,ij->i", points - surface[nearest], normals[nearest])
        out.append(float(max(behind.max(), 0.0)))
    return tuple(out)


def degrade_scan(
    points, rng, *, noise=0.0, outliers=0.0, remove=None, radius=60.0, span=(0.3, 0.8)
):
    """A degraded copy of a scan: range noise, outliers, a missing forearm part.

    Parameters
    ----------
    points : (n, 3) float
        mm.
    rng : int or numpy.random.Generator
    noise : float
        SD of isotropic Gaussian noise added to every point, mm.
    outliers : float
        Fraction of the points replaced by points drawn uniformly in the
        scan's bounding box grown by 100 mm.
    remove : ((3,), (3,)) float, optional
        Elbow and wrist centres: points within ``radius`` of the segment
        between fractions ``span`` of the way from elbow to wrist are removed.

    Returns
    -------
    (m, 3) float

    Examples
    --------
    >>> p = np.zeros((1000, 3))
    >>> q = degrade_scan(p, 0, outliers=0.01)
    >>> len(q), int((np.abs(q) > 0).any(axis=1).sum())
    (1000, 10)
    """
    from .._validation import check_points

    points = check_points(points).astype(float, copy=True)
    rng = check_rng(rng)
    if not (noise >= 0 and 0 <= outliers < 1):
        raise InputError(f"expected noise >= 0 and outliers in [0, 1), got {noise} and {outliers}")
    if remove is not None:
        elbow, wrist = (np.asarray(v, dtype=float) for v in remove)
        a, b = elbow + span[0] * (wrist - elbow), elbow + span[1] * (wrist - elbow)
        t = np.clip((points - a) @ (b - a) / max((b - a) @ (b - a), 1e-12), 0.0, 1.0)
        near = np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1) < radius
        points = points[~near]
    if noise:
        points += rng.normal(0.0, noise, points.shape)
    k = int(round(outliers * len(points)))
    if k:
        lo, hi = points.min(axis=0) - 100.0, points.max(axis=0) + 100.0
        pick = rng.choice(len(points), k, replace=False)
        points[pick] = rng.uniform(lo, hi, (k, 3))
    return points
