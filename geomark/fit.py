"""The model fit: the anny body fitted to a scan, the markers read off it.

``method="fit"`` registers the anny body model (:mod:`geomark.synth.body`) to
a scan the way SMPL-fitting tools register theirs: shape (anny's phenotype
and the local changes of :data:`~geomark.synth.body.LOCAL_CHANGES`, bounded
as in the ANSUR II population fit) and pose (the angles of
:class:`~geomark.synth.body.Pose` and a translation) are fitted by
Levenberg–Marquardt to a robust (Geman–McClure) point-to-surface distance,
and the 13 markers are read off the fitted body exactly as the synthetic
truth is made: CAESAR landmark vertices
(:func:`geomark.synth.landmarks.landmark_vertices`) through
:func:`geomark.truth.truth_markers`::

    scan → preprocess → take_apart → place_joints   (the geomark method: the start)
                  └────────────→ fit_body ─→ landmarks → truth_markers → check → MarkerSet

The fit alternates correspondences and Gauss–Newton steps (ICP): every
iteration poses the whole mesh, pairs each of a few thousand scan points
(drawn with the estimator's ``random_state``) with its nearest vertex
(point-to-plane residual) and, where the scan covers the body, a fixed
subset of vertices with their nearest scan point (only the vertices facing
the camera when the scan is a single front view); the Jacobian is taken by
forward differences in one batched pass of the model. The robust scale
shrinks from coarse to fine over the iterations.

torch and anny (the ``synth`` extra) are imported late, so ``import
geomark`` works without them; asking for the fit without them raises a
one-line :class:`~geomark.errors.MissingExtraError`.
"""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from . import pipeline
from ._validation import check_positive_int, check_rng
from .errors import GeomarkError, InputError, require
from .estimate import MarkerEstimator, _Clock
from .markers import MARKER_NAMES
from .solid.parts import trunk_view

#: Bounds of the fitted phenotype values (anny's ``age`` 0.76–0.84 spans the
#: adults of ANSUR II: 0.77 is 18 years, 0.83 is 64).
PHENOTYPE_BOUNDS = {
    "gender": (0.0, 1.0),
    "age": (0.76, 0.84),
    "muscle": (0.0, 1.0),
    "weight": (0.0, 1.0),
    "height": (0.0, 1.0),
    "proportions": (0.0, 1.0),
}

#: Robust scale of the Geman–McClure loss at the first and the last
#: iteration, mm (geometric in between): coarse first, so that parts far
#: from their points still pull; fine last, so that the body's own surface
#: noise and the scan's stray points do not.
SIGMA_START, SIGMA_END = 60.0, 8.0

#: Weight of the body→scan term beside the scan→body one.
BODY_TO_SCAN = 0.5

#: Prior spreads: the shape's (logits of the phenotype, local changes) and
#: the pose perturbations' (degrees) around anny's mean and the CAESAR pose.
#: Each parameter adds (value / spread · :data:`PRIOR_WEIGHT`)² to the cost
#: (in mm², beside the mean squared robust distance): weak, they only settle
#: what the scan leaves open (a front view's depth; a shrug against a longer
#: upper arm).
PRIOR_SPREAD = {
    "phenotype": 1.5,
    "local": 0.8,
    "elevation": 8.0,
    "protraction": 10.0,
    "head_tilt": 15.0,
    "head_turn": 20.0,
    "lean": 4.0,
}

#: Residual of one prior spread, mm.
PRIOR_WEIGHT = 0.3

#: A fit whose median scan→body distance exceeds this (mm) is flagged on
#: every marker (:data:`FLAG_FIT_RESIDUAL`).
RESIDUAL_LIMIT = 12.0

#: Flag: the fitted body does not follow the scan (median distance above
#: :data:`RESIDUAL_LIMIT`).
FLAG_FIT_RESIDUAL = "fit_residual"
#: Flag: the fit stopped at ``max_iter`` while still improving.
FLAG_NOT_CONVERGED = "not_converged"

#: Share of the iterations in which only the pose, the translation and the
#: phenotype move (the local changes join after them).
POSE_FIRST = 0.3

#: Step of the forward-difference Jacobian (logits, radians, metres).
_STEP = 1e-6


@dataclasses.dataclass(frozen=True)
class BodyFit:
    """The body fitted to one scan.

    Attributes
    ----------
    params : (p,) float
        The unconstrained parameter vector (logits, tanh arguments, radians,
        metres of translation).
    phenotype, local_changes : dict of str to float
        The fitted shape, in :func:`geomark.synth.body.make_body`'s terms.
    pose : dict of str to float
        The fitted pose angles, degrees (``feet_apart``: mm).
    translation : (3,) float
        Where the model's origin lies in the prepared scan, mm.
    vertices : (v, 3) float
        The fitted mesh in the prepared scan's frame, mm.
    landmarks : dict of str to (3,) float
        The CAESAR landmark vertices of the fitted mesh, mm.
    points : (13, 3) float
        The markers (:func:`geomark.truth.truth_markers` of the landmarks).
    residual : float
        Median distance of the fitted scan points to the body, mm.
    cost : (iterations + 1,) float
        The robust cost after each iteration (its first entry the start's).
    converged : bool
        The last iterations changed the cost by less than 0.1 %.
    front_only : bool
        The scan was taken as a single front view (no body→scan pull on the back).
    """

    params: np.ndarray
    phenotype: dict
    local_changes: dict
    pose: dict
    translation: np.ndarray
    vertices: np.ndarray
    landmarks: dict
    points: np.ndarray
    residual: float
    cost: np.ndarray
    converged: bool
    front_only: bool


@dataclasses.dataclass(frozen=True)
class FitStages:
    """Every intermediate result of one estimate of the fit method.

    Attributes
    ----------
    prepared : PreparedScan
    start : (13, 3) float or None
        The geomark method's markers the fit started from (None when that
        method could not take the scan apart; the fit then starts from the
        CAESAR pose).
    fit : BodyFit
    points : (13, 3) float
        The markers in the prepared scan's frame (CAESAR, mm).
    checks : dict of str to list of str
        The anatomy checks' flags.
    markers : MarkerSet
    seconds : dict of str to float
    """

    prepared: object
    start: object
    fit: BodyFit
    points: np.ndarray
    checks: dict
    markers: object
    seconds: dict

    @property
    def flags(self):
        """dict of str to list of str : the markers' flags."""
        return self.markers.flags


class Fit(MarkerEstimator):
    """The model fit: anny's body registered to the scan, markers off its landmarks.

    Parameters
    ----------
    n_points : int
        Scan points the fit is measured on, drawn with ``random_state``.
    n_body : int
        Body vertices pulled towards the scan (where the scan covers them).
    max_iter : int
        Levenberg–Marquardt iterations (each with fresh correspondences).
    preprocess_params : dict, optional
        Further keyword arguments of :func:`geomark.preprocess.prepare_scan`.
    name : str
        The markers' ``method``.
    random_state : int or numpy.random.Generator, optional
        Seed of every random choice (preprocessing, the points drawn).

    Examples
    --------
    >>> Fit().max_iter
    40
    """

    def __init__(
        self,
        *,
        n_points=3000,
        n_body=1500,
        max_iter=40,
        preprocess_params=None,
        name="fit",
        random_state=None,
    ):
        self.n_points = n_points
        self.n_body = n_body
        self.max_iter = max_iter
        self.preprocess_params = preprocess_params
        self.name = name
        self.random_state = random_state

    def _estimate(self, scan):
        start_time = time.perf_counter()
        n_points = check_positive_int(self.n_points, "n_points")
        n_body = check_positive_int(self.n_body, "n_body")
        max_iter = check_positive_int(self.max_iter, "max_iter")
        # the extra first: a user without it learns so before the preprocessing
        require("torch", "synth")
        require("anny", "synth")
        rng = check_rng(self.random_state)
        prepare_rng, fit_rng = (
            np.random.default_rng(seed) for seed in rng.integers(0, 2**63 - 1, size=2)
        )
        clock = _Clock()
        prepared = pipeline.preprocess(scan, self.preprocess_params, rng=prepare_rng)
        clock.lap("preprocess")
        start = start_markers(prepared)
        clock.lap("start")
        fitted = fit_body(
            prepared.points,
            start,
            stature=prepared.stature,
            n_points=n_points,
            n_body=n_body,
            max_iter=max_iter,
            rng=fit_rng,
        )
        clock.lap("fit")
        checks = pipeline.check(fitted.points, prepared)
        clock.lap("check")
        markers = pipeline.markers_in_input(
            prepared, fitted.points, [fit_flags(fitted), checks], method=self.name,
            scan=getattr(scan, "name", ""), seconds=time.perf_counter() - start_time,
        )  # fmt: skip
        return FitStages(prepared, start, fitted, fitted.points, checks, markers, clock.seconds)


def start_markers(prepared):
    """The geomark method's markers of a prepared scan (the fit's start), or None.

    None when it cannot take the scan apart (the fit then starts from the
    CAESAR pose) or leaves a marker out.
    """
    try:
        parts = pipeline.take_apart(prepared)
        points, _ = pipeline.place_joints(parts, prepared)
    except GeomarkError:
        return None
    points = np.asarray(points, dtype=np.float64)
    return points if np.isfinite(points).all() else None


def fit_flags(fitted):
    """Flags of every marker from the fit's quality (:data:`FLAG_FIT_RESIDUAL`, ...)."""
    flags = []
    if fitted.residual > RESIDUAL_LIMIT:
        flags.append(FLAG_FIT_RESIDUAL)
    if not fitted.converged:
        flags.append(FLAG_NOT_CONVERGED)
    return {name: list(flags) for name in MARKER_NAMES}


def fit_body(points, start=None, *, stature, n_points=3000, n_body=1500, max_iter=40, rng=None):
    """Fit the anny body to scan points; the markers off its landmarks.

    Parameters
    ----------
    points : (n, 3) float
        The prepared scan: mm, CAESAR frame, floor at z = 0.
    start : (13, 3) float, optional
        Markers to start the pose from (the geomark method's), in
        :data:`~geomark.markers.MARKER_NAMES` order; None: the CAESAR pose.
    stature : float
        Floor to the top of the head, mm (sets the starting height).
    n_points, n_body, max_iter : int
        See :class:`Fit`.
    rng : int or numpy.random.Generator, optional
        Draws the scan points and the body vertices the fit uses.

    Returns
    -------
    BodyFit
    """
    torch = require("torch", "synth")
    from .synth.body import body_model, one_torch_thread

    rng = check_rng(rng)
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) < 100:
        raise InputError(f"expected the prepared scan as (n >= 100, 3) points, got {points.shape}")
    # one BLAS thread too: the fit's many small products are slowest when
    # threads compete for a busy machine, and one order of sums is reproducible
    with one_torch_thread(), torch.no_grad(), threadpool_limits(1):
        model = _fit_model(body_model())
        sample = points[rng.choice(len(points), size=min(n_points, len(points)), replace=False)]
        # the body→scan pairs look into a denser sample: a vertex' nearest
        # scan point should be on the surface, not a sampling gap away
        dense = points[rng.choice(len(points), size=min(8 * n_points, len(points)), replace=False)]
        body_idx = np.sort(
            rng.choice(model.n_vertices, size=min(n_body, model.n_vertices), replace=False)
        )
        front_only = is_front_view(points, stature)
        data = {
            "sample": sample,
            "tree": cKDTree(dense),
            "dense": dense,
            "body_idx": body_idx,
            "front_only": front_only,
        }
        fits = []
        # a start far off (the geomark method misled) can end in a body that
        # does not follow the scan: then the CAESAR pose is tried too
        for begin in (start, None) if start is not None else (None,):
            x = initial_params(model, begin, stature, points)
            x, cost, converged = _levenberg_marquardt(model, x, data, max_iter)
            fits.append(_body_fit(model, x, sample, cost, converged, front_only))
            if fits[-1].residual <= RESIDUAL_LIMIT:
                break
        return min(fits, key=lambda fit: fit.residual)


def is_front_view(points, stature):
    """Whether a prepared scan sees the body from the front only (a flash LADAR view):
    the geomark method's own test, :func:`geomark.solid.parts.trunk_view`."""
    return not trunk_view(points, stature)[1]


@functools.lru_cache(maxsize=1)
def _fit_model(model):
    """The :class:`_FitModel` of anny's model, built once per process."""
    return _FitModel(model)


class _FitModel:
    """The anny model with the fit's parameter vector: (b, p) → posed vertices, mm."""

    def __init__(self, model):
        from .synth.body import (
            LOCAL_CHANGES,
            LOCAL_RANGE,
            PHENOTYPE_NAMES,
            POSE_ANGLES,
            SIDED_ANGLES,
        )
        from .synth.landmarks import landmark_vertices

        self.torch = require("torch", "synth")
        self.model = model
        self.n_vertices = int(model.template_vertices.shape[0])
        self.faces = np.asarray(model.faces, dtype=np.int64)
        self.phenotype_names = PHENOTYPE_NAMES
        self.local_names = LOCAL_CHANGES
        self.local_range = LOCAL_RANGE
        self.n_phen, self.n_local = len(PHENOTYPE_NAMES), len(LOCAL_CHANGES)
        # the fitted pose angles, in the parameter vector's order: the
        # POSE_ANGLES of geomark.synth.body, sided ones as (left, right)
        self.slots = tuple(
            (name, side)
            for name in POSE_ANGLES
            for side in ((0, 1) if name in SIDED_ANGLES else (None,))
        )
        self.pose_at = self.n_phen + self.n_local
        self.shift_at = self.pose_at + len(self.slots)
        self.n_params = self.shift_at + 3
        bounds = np.array([PHENOTYPE_BOUNDS[name] for name in PHENOTYPE_NAMES])
        self.lo, self.span = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
        self.landmarks = landmark_vertices()
        self.skin = model.dense_vertex_bone_weights.to_sparse()
        # the blend shapes vertex-major (v, 3, k): a subset of vertices is
        # then one contiguous gather, not 170 strided ones
        self.shapes = model.blendshapes.permute(1, 2, 0).contiguous()

    def shape(self, x):
        """Phenotype (b, 6) and local changes (b, k) of parameter rows ``x``."""
        torch = self.torch
        phen = torch.as_tensor(self.lo) + torch.as_tensor(self.span) * torch.sigmoid(
            x[:, : self.n_phen]
        )
        local = self.local_range * torch.tanh(x[:, self.n_phen : self.pose_at])
        return phen, local

    def angles(self, x):
        """The pose-angle dict of :func:`geomark.synth.body.pose_angles` for rows ``x``."""
        out = {}
        for j, (name, side) in enumerate(self.slots):
            column = x[:, self.pose_at + j]
            if side is None:
                out[name] = column
            else:
                out.setdefault(name, [None, None])[side] = column
        return {k: tuple(v) if isinstance(v, list) else v for k, v in out.items()}

    def vertices(self, x, subset=None):
        """(b, m, 3) posed vertices (all, or ``subset``) in the scan's frame, mm.

        :func:`geomark.synth.body.posed_model`'s forward pass, two shortcuts
        taken for speed: each vertex is skinned by the few bones that carry
        it (at most 9, ~2.5 on average: a sparse product rather than a
        dense sum over all 104), and rows of ``x`` that share their shape share one blend.
        """
        from .synth.body import blend_coefficients, bone_transforms

        torch = self.torch
        model = self.model
        x = torch.as_tensor(np.atleast_2d(x), dtype=torch.float64)
        phen, local = self.shape(x)
        coeffs = blend_coefficients(model, phen, local)
        unique, which = torch.unique(coeffs, dim=0, return_inverse=True)
        if subset is None:
            template, shapes, weights = model.template_vertices, self.shapes, self.skin
        else:
            idx = torch.as_tensor(subset)
            template, shapes = model.template_vertices[idx], self.shapes[idx]
            weights = model.dense_vertex_bone_weights[idx].to_sparse()
        # (v·3, k) · (k, u): one matrix product per distinct shape row
        offsets = (shapes.reshape(-1, shapes.shape[-1]) @ unique.T).reshape(len(template), 3, -1)
        rest = (template[None] + offsets.permute(2, 0, 1))[which]
        transforms, _ = bone_transforms(model, coeffs, self.angles(x))
        # skinning as one sparse product: (vertices × bones) · (bones × rows·12),
        # then each vertex' blended [A | t] applied in (vertex, row) order
        # (the permuted (row, vertex) layout is several times slower)
        b, n_bones = transforms.shape[:2]
        flat = transforms[..., :3, :].reshape(b, n_bones, 12).permute(1, 0, 2)
        blend = torch.sparse.mm(weights, flat.reshape(n_bones, b * 12))
        blend = blend.reshape(len(template), b, 3, 4)
        r = rest.transpose(0, 1)
        posed = blend[..., 3] + sum(blend[..., j] * r[..., j : j + 1] for j in range(3))
        posed = posed.transpose(0, 1)
        return (posed * 1000.0 + x[:, None, self.shift_at :] * 1000.0).numpy()


def initial_params(model, start, stature, points):
    """The parameter vector the fit starts from.

    The phenotype's height from the stature (anny's mean adult is ~1.70 m,
    ±0.25 m over the parameter's range), everything else of the shape at
    anny's mean; the pose from the starting markers (feet apart from the
    ankles, each arm's abduction and elbow flexion from shoulder, elbow and
    wrist, the yaw from the hips) or the CAESAR pose; the translation puts
    the soles on the floor and the pelvis on the start's hips (or the body's
    centre on the scan's).
    """
    x = np.zeros(model.n_params)
    phen = {"gender": 0.5, "age": 0.8, "muscle": 0.5, "weight": 0.5, "proportions": 0.5}
    phen["height"] = float(np.clip(0.5 + (stature / 1000.0 - 1.70) / 0.5, 0.1, 0.9))
    for i, name in enumerate(model.phenotype_names):
        u = (phen[name] - model.lo[i]) / model.span[i]
        x[i] = np.log(u / (1.0 - u))
    pose = _start_pose(start)
    for j, (name, side) in enumerate(model.slots):
        x[model.pose_at + j] = pose[name] if side is None else pose[name][side]
    body = model.vertices(x)[0]
    shift = np.empty(3)
    if start is None:
        shift[:2] = np.median(points[:, :2], axis=0) - np.median(body[:, :2], axis=0)
    else:
        hips = start[[MARKER_NAMES.index("left_hip"), MARKER_NAMES.index("right_hip")]].mean(0)
        rig_hips = model.vertices(x, _hip_vertices(model))[0].mean(0)
        shift[:2] = hips[:2] - rig_hips[:2]
    shift[2] = -body[:, 2].min()
    x[model.shift_at :] = shift / 1000.0
    return x


def _hip_vertices(model):
    """The ASIS and PSIS landmark vertices (their mean is near the hip centres' midpoint)."""
    names = ("Lt. ASIS", "Rt. ASIS", "Lt. PSIS", "Rt. PSIS")
    return np.array([model.landmarks[n] for n in names])


def _start_pose(start):
    """Pose angles (radians; feet_half in m) from starting markers, or the CAESAR pose."""
    pose = {
        "feet_half": 0.15,
        "abduction": [np.radians(20.0)] * 2,
        "flexion": [np.radians(5.0)] * 2,
        "elevation": [0.0, 0.0],
        "protraction": [0.0, 0.0],
        "yaw": 0.0,
        "head_tilt": 0.0,
        "head_turn": 0.0,
        "lean": 0.0,
    }
    if start is None:
        return pose
    at = {name: start[i] for i, name in enumerate(MARKER_NAMES)}
    hips = at["left_hip"] - at["right_hip"]
    yaw = float(np.clip(np.arctan2(hips[1], hips[0]), -0.35, 0.35))
    pose["yaw"] = yaw
    # undo the yaw so the arm angles are those of the body's own coronal plane
    c, s = np.cos(-yaw), np.sin(-yaw)
    turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    # the head's sideways tilt: the head marker (between the ears) leans off
    # the shoulders' midpoint about the neck's base
    neck = turn @ (at["head"] - (at["left_shoulder"] + at["right_shoulder"]) / 2)
    pose["head_tilt"] = float(np.clip(np.arctan2(neck[0], neck[2]), -0.5, 0.5))
    ankles = at["left_ankle"] - at["right_ankle"]
    pose["feet_half"] = float(np.clip(np.hypot(ankles[0], ankles[1]) / 2000.0, 0.03, 0.3))
    for k, (side, sign) in enumerate((("left", 1.0), ("right", -1.0))):
        upper = turn @ (at[f"{side}_elbow"] - at[f"{side}_shoulder"])
        fore = turn @ (at[f"{side}_wrist"] - at[f"{side}_elbow"])
        abduction = np.arctan2(sign * upper[0], -upper[2])
        pose["abduction"][k] = float(np.clip(abduction, 0.0, np.radians(80.0)))
        cos = upper @ fore / (np.linalg.norm(upper) * np.linalg.norm(fore) + 1e-9)
        pose["flexion"][k] = float(np.clip(np.arccos(np.clip(cos, -1, 1)), 0.0, np.radians(90.0)))
    return pose


def vertex_normals(vertices, faces):
    """(v, 3) unit area-weighted vertex normals of a triangle mesh."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    face_normals = np.cross(b - a, c - a)
    normals = np.zeros_like(vertices)
    for i in range(3):
        normals += np.stack(
            [np.bincount(faces[:, i], face_normals[:, d], len(vertices)) for d in range(3)], 1
        )
    return normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)


def _weights(distance, sigma):
    """Geman–McClure IRLS weights: ρ(d) = d²σ²/(σ² + d²) has ψ(d)/d ∝ (σ²/(σ² + d²))²."""
    return (sigma**2 / (sigma**2 + distance**2)) ** 2


def _pairs(model, x, *, sample, tree, dense, body_idx, front_only, sigma):
    """Correspondences at ``x``: the vertices, targets, normals and weights of both terms.

    Returns
    -------
    subset : (m,) int
        The vertices the residuals need.
    terms : list of (slots, targets, normals, weights)
        Per term: positions in ``subset``, the points the vertices should
        reach, the normals the residual is measured along, the weights.
    """
    vertices = model.vertices(x)[0]
    normals = vertex_normals(vertices, model.faces)
    nearest, to_body = _to_body(vertices, normals, sample)
    w_scan = _weights(to_body, sigma) / len(sample)
    # body → scan: vertices the scan can see, to their nearest scan point
    body_n = normals[body_idx]
    seen = body_n[:, 1] < -0.2 if front_only else np.ones(len(body_idx), bool)
    idx = body_idx[seen]
    distance, near = tree.query(vertices[idx])
    w_body = BODY_TO_SCAN * _weights(distance, sigma) / max(len(idx), 1)
    subset, inverse = np.unique(np.concatenate([nearest, idx]), return_inverse=True)
    inverse = inverse.ravel()
    terms = [
        (inverse[: len(nearest)], sample, normals[nearest], w_scan),
        (inverse[len(nearest) :], dense[near], normals[idx], w_body),
    ]
    return subset, terms


def _to_body(vertices, normals, sample):
    """Each scan point's nearest vertex and its distance to that vertex' tangent plane, mm."""
    _, nearest = cKDTree(vertices).query(sample)
    return nearest, np.abs(((sample - vertices[nearest]) * normals[nearest]).sum(1))


def _residuals(model, x_rows, subset, terms):
    """(b, r) residuals of parameter rows under fixed correspondences, mm."""
    v = model.vertices(x_rows, subset)
    parts = []
    for slots, targets, normals, weights in terms:
        d = ((v[:, slots] - targets) * normals).sum(-1)
        parts.append(np.sqrt(weights) * d)
    parts.append(_prior(model, x_rows))
    return np.concatenate(parts, axis=1)


def _prior(model, x_rows):
    """(b, q) prior residuals (:data:`PRIOR_SPREAD`), mm."""
    x_rows = np.atleast_2d(x_rows)
    # gender and age are free: the scan tells them or nothing does
    phen = x_rows[:, 2 : model.n_phen] / PRIOR_SPREAD["phenotype"]
    local = model.local_range * np.tanh(x_rows[:, model.n_phen : model.pose_at])
    parts = [phen, local / PRIOR_SPREAD["local"]]
    for j, (name, _) in enumerate(model.slots):
        if name in PRIOR_SPREAD:
            angle = x_rows[:, model.pose_at + j : model.pose_at + j + 1]
            parts.append(angle / np.radians(PRIOR_SPREAD[name]))
    return PRIOR_WEIGHT * np.concatenate(parts, 1)


def _levenberg_marquardt(model, x, data, max_iter):
    """Iterate correspondences and damped Gauss–Newton steps; returns x, costs, converged.

    The body starts between the genders (anny's gender 0.5, from
    :func:`initial_params`): a male and a female start, the better one kept
    after the pose iterations, was tried and was no better on the first
    "report" subjects (the costs at that stage's coarse scale do not tell
    the right gender) for 30 % more time.
    """
    x, costs, converged = _iterate(model, x, data, max_iter)
    return x, np.array(costs), converged or max_iter == 1


def _iterate(model, x, data, max_iter):
    """``max_iter`` LM iterations; returns x, costs, converged."""
    costs = []
    damping = 1e-3
    # the local changes wait until the pose has settled: early on, with the
    # limbs still off, they would bend the body's proportions to the pose's
    # error (an upper arm lengthened for a shoulder too high) and stay there
    posing = np.ones(model.n_params, bool)
    posing[model.n_phen : model.pose_at] = False
    for it in range(max_iter):
        sigma = SIGMA_START * (SIGMA_END / SIGMA_START) ** (it / max(max_iter - 1, 1))
        free = posing if it < POSE_FIRST * max_iter else np.ones(model.n_params, bool)
        subset, terms = _pairs(model, x, sigma=sigma, **data)
        rows = np.vstack([x, x + _STEP * np.eye(model.n_params)[free]])
        r_all = _residuals(model, rows, subset, terms)
        r = r_all[0]
        jac = np.zeros((len(r), model.n_params))
        jac[:, free] = (r_all[1:] - r).T / _STEP
        cost = float(r @ r)
        if not costs:
            costs.append(cost)
        normal = jac.T @ jac
        gradient = jac.T @ r
        # frozen parameters: a unit diagonal keeps the system regular, their step is 0
        diag = np.where(free, np.diag(normal), 1.0) + 1e-9
        for _ in range(6):
            step = np.linalg.solve(normal + damping * np.diag(diag), -gradient)
            trial = x + step
            r_trial = _residuals(model, trial, subset, terms)[0]
            new = float(r_trial @ r_trial)
            if new < cost:
                x = trial
                damping = max(damping / 3.0, 1e-7)
                break
            damping *= 4.0
        else:
            new = cost
        costs.append(new)
        # converged: the last step at the final scale gained under 0.1 %
        if sigma <= SIGMA_END * 1.2 and cost - new < 1e-3 * cost:
            return x, costs, True
    return x, costs, False


def _body_fit(model, x, sample, cost, converged, front_only):
    """The :class:`BodyFit` of parameters ``x``: the mesh, landmarks and markers."""
    from .truth import truth_markers

    vertices = model.vertices(x)[0]
    landmarks = {name: vertices[i].copy() for name, i in model.landmarks.items()}
    points = truth_markers(landmarks).to_array()
    _, distance = _to_body(vertices, vertex_normals(vertices, model.faces), sample)
    torch = model.torch
    phen, local = model.shape(torch.as_tensor(x[None]))
    pose = {}
    for j, (name, side) in enumerate(model.slots):
        value = float(x[model.pose_at + j])
        label = name if side is None else f"{name}_{'left' if side == 0 else 'right'}"
        pose[label] = value * 2000.0 if name == "feet_half" else float(np.degrees(value))
    pose["feet_apart"] = pose.pop("feet_half")
    return BodyFit(
        params=x,
        phenotype=dict(zip(model.phenotype_names, map(float, phen[0]))),
        local_changes=dict(zip(model.local_names, map(float, local[0]))),
        pose=pose,
        translation=x[model.shift_at :] * 1000.0,
        vertices=vertices,
        landmarks=landmarks,
        points=points,
        residual=float(np.median(distance)),
        cost=cost,
        converged=bool(converged),
        front_only=bool(front_only),
    )
