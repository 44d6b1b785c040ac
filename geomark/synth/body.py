"""The anny body model: loading, shape parameters and the CAESAR standing pose.

anny (a MakeHuman-based parametric body, CPU torch) works in metres in a frame
that already is the CAESAR one: z up, x towards the subject's left, the subject
facing −y, origin at the pelvis. Everything here returns millimetres with the
floor (the lowest sole vertex) at z = 0.

torch and anny are imported late (:func:`geomark.errors.require`), only when a
body is built, so ``import geomark.synth`` works without the ``synth`` extra.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import os
from pathlib import Path

import numpy as np

from .._validation import check_rng
from ..errors import InputError, require

#: Phenotype parameters of anny, all in [0, 1]. ``gender`` 0 is male, 1 female;
#: ``age`` 0.77 is 18 years and 0.83 is 64 years (anny's morphological age map).
PHENOTYPE_NAMES = ("gender", "age", "muscle", "weight", "height", "proportions")

#: anny local-change blend shapes the population fit uses (each in
#: [−LOCAL_RANGE, LOCAL_RANGE]):
#: the limb lengths, breadths and trunk proportions ANSUR II measures, plus
#: trunk depth and girths so that mass can follow without changing lengths,
#: and the feet's height (malleolus height above the sole).
LOCAL_CHANGES = (
    "measure-upperarm-length-incr",
    "measure-lowerarm-length-incr",
    "measure-upperleg-height-incr",
    "measure-lowerleg-height-incr",
    "measure-shoulder-dist-incr",
    "hip-scale-horiz-incr",
    "torso-scale-horiz-incr",
    "measure-hips-circ-incr",
    "measure-neck-height-incr",
    "torso-scale-vert-incr",
    "measure-napetowaist-dist-incr",
    "measure-waist-circ-incr",
    "torso-scale-depth-incr",
    "head-scale-vert-incr",
    "hip-trans-out",
    "l-foot-scale-vert-incr",
    "r-foot-scale-vert-incr",
)

#: Range of the local changes. anny's targets are made for [−1, 1]; up to 1.5
#: is a mild linear extrapolation that lets the fit reach the shortest upper
#: arms of ANSUR II (anny's arm cannot be made short enough otherwise).
LOCAL_RANGE = 1.5

#: Environment variable naming the anny cache directory; geomark's default is
#: ``~/.cache/geomark/anny`` (the first build takes ~60-80 s).
CACHE_ENV = "ANNY_CACHE_DIR"
DEFAULT_CACHE_DIR = Path.home() / ".cache" / "geomark" / "anny"


@dataclasses.dataclass
class Pose:
    """The standing pose of one subject: by default the CAESAR pose (upright,
    feet apart, arms straight and away from the body, palms facing the
    thighs); the other fields perturb it the way real scans do.

    Attributes
    ----------
    feet_apart : float
        Distance between the two ankle joint centres, mm.
    arm_abduction : (2,) float
        Angle between each arm (shoulder to wrist) and the vertical, degrees,
        (left, right).
    elbow_flexion : (2,) float
        Elbow flexion, degrees, (left, right); 0 is a straight arm, the
        forearm bends forwards.
    yaw : float
        Rotation of the whole body about the vertical, degrees (the subject
        stands on footprints, so only a few degrees).
    shoulder_elevation : (2,) float
        Shrug: each clavicle turned up about its medial end, degrees
        (left, right); the arm keeps its direction.
    head_tilt : float
        Sideways bend of the neck, degrees, positive towards the subject's left.
    head_turn : float
        Rotation of the head and neck about the vertical, degrees, positive
        towards the subject's left.
    lean : float
        Sideways lean of everything above the pelvis (trunk, arms, head),
        degrees, positive towards the subject's left.
    protraction : (2,) float
        Each clavicle turned forwards about the vertical at its medial end,
        degrees (left, right): rounded shoulders; the arm keeps its direction.
    touch : bool
        The arms hang so that the hands touch the thighs (the abduction is
        lowered on the mesh until they do, see :func:`geomark.synth.make_subject`).
    """

    feet_apart: float = 300.0
    arm_abduction: tuple = (25.0, 25.0)
    elbow_flexion: tuple = (3.0, 3.0)
    yaw: float = 0.0
    shoulder_elevation: tuple = (0.0, 0.0)
    head_tilt: float = 0.0
    head_turn: float = 0.0
    lean: float = 0.0
    protraction: tuple = (0.0, 0.0)
    touch: bool = False

    def to_dict(self):
        """Plain JSON-able dict.

        The perturbations (shoulder elevation, head, lean) are written only
        when set, so the CAESAR pose's record stays what it always was.
        """
        out = {
            "feet_apart": float(self.feet_apart),
            "arm_abduction": [float(v) for v in self.arm_abduction],
            "elbow_flexion": [float(v) for v in self.elbow_flexion],
            "yaw": float(self.yaw),
        }
        for name in _PERTURBATIONS:
            value = getattr(self, name)
            if np.any(np.asarray(value) != 0.0):
                if isinstance(value, tuple):
                    value = [float(v) for v in value]
                out[name] = value if isinstance(value, (bool, list)) else float(value)
        return out


#: Pose fields that only perturbed poses set (0 in the CAESAR pose).
_PERTURBATIONS = ("shoulder_elevation", "head_tilt", "head_turn", "lean", "protraction", "touch")

#: Ranges of the perturbed poses of :func:`sample_pose`: each perturbation is
#: drawn with probability 1/2 (otherwise the CAESAR value is kept), uniformly
#: in its range (degrees; mm for the feet). Raised arms: mean abduction; bent
#: elbows: flexion of each elbow; legs together: ankle-centre distance (100 mm
#: puts the thighs and knees in contact); shrug: each clavicle; head: tilt and
#: turn within ± the value; lean: ± the value. "wide" is the tuning range,
#: "wider" reaches what real scans of people not coached into the pose show.
POSE_RANGES = {
    "wide": {
        "arm_abduction": (35.0, 50.0),
        "elbow_flexion": (10.0, 40.0),
        "feet_apart": (130.0, 200.0),
        "shoulder_elevation": (2.0, 8.0),
        "head_tilt": 15.0,
        "head_turn": 20.0,
        "lean": 3.0,
    },
    "wider": {
        "arm_abduction": (35.0, 60.0),
        "elbow_flexion": (10.0, 60.0),
        "feet_apart": (100.0, 200.0),
        "shoulder_elevation": (2.0, 12.0),
        "head_tilt": 25.0,
        "head_turn": 30.0,
        "lean": 5.0,
    },
}


#: Pose spans of the yardstick populations (:data:`geomark.synth.POPULATIONS`):
#: unlike :data:`POSE_RANGES` every parameter is drawn for every subject,
#: uniformly in its range (± the value where one number is given). With
#: probability ``hang`` the arms hang (mean abduction in ``hang_abduction``,
#: elbows in ``hang_flexion``; :func:`geomark.synth.make_subject` then
#: lowers them until the hands meet the thighs, ``Pose.touch``); otherwise the mean
#: abduction is drawn in ``arm_abduction`` and each arm differs from it by
#: N(0, 3°). "tune" is what held-out real scans show (issue 11); "report" is
#: wider in every parameter.
SPAN_RANGES = {
    "tune": {
        "hang": 0.25,
        "hang_abduction": (3.0, 8.0),
        "hang_flexion": (0.0, 15.0),
        "arm_abduction": (8.0, 45.0),
        "elbow_flexion": (0.0, 60.0),
        "feet_apart": (100.0, 450.0),
        "shoulder_elevation": (0.0, 10.0),
        "protraction": (0.0, 15.0),
        "head_tilt": 15.0,
        "head_turn": 20.0,
        "lean": 3.0,
    },
    "report": {
        "hang": 0.3,
        "hang_abduction": (2.0, 8.0),
        "hang_flexion": (0.0, 20.0),
        "arm_abduction": (8.0, 55.0),
        "elbow_flexion": (0.0, 70.0),
        "feet_apart": (90.0, 480.0),
        "shoulder_elevation": (0.0, 14.0),
        "protraction": (0.0, 20.0),
        "head_tilt": 25.0,
        "head_turn": 30.0,
        "lean": 5.0,
    },
}


def sample_pose(rng, pose_range="caesar"):
    """A natural standing pose.

    ``"caesar"``: feet 20–40 cm apart and arms 15–35° from the vertical, as in
    the CAESAR scanning protocol (subjects clear their arms from the torso);
    the two arms differ a little, as people's do. ``"wide"`` and ``"wider"``
    add, each with probability 1/2, the perturbations of
    :data:`POSE_RANGES`: raised arms, bent elbows, legs together, shrugged
    shoulders, a tilted and turned head, a sideways lean.

    Parameters
    ----------
    rng : int or numpy.random.Generator
    pose_range : {"caesar", "wide", "wider", "tune", "report"}
        The same rng gives the same CAESAR pose as before the perturbations
        existed. ``"tune"`` and ``"report"`` draw every parameter in the
        spans of :data:`SPAN_RANGES`.

    Returns
    -------
    Pose

    Examples
    --------
    >>> sample_pose(0).head_tilt, sample_pose(0, "wider").feet_apart < 400
    (0.0, True)
    """
    rng = check_rng(rng)
    if pose_range == "caesar":
        mean_abduction = rng.uniform(18.0, 32.0)
        return Pose(
            feet_apart=float(rng.uniform(200.0, 400.0)),
            arm_abduction=tuple(
                float(np.clip(mean_abduction + rng.normal(0, 2.0), 15.0, 35.0)) for _ in range(2)
            ),
            elbow_flexion=tuple(float(v) for v in rng.uniform(0.0, 8.0, 2)),
            yaw=float(rng.normal(0.0, 1.5)),
        )
    if pose_range in SPAN_RANGES:
        return _span_pose(rng, SPAN_RANGES[pose_range])
    if pose_range not in POSE_RANGES:
        names = ["caesar", *POSE_RANGES, *SPAN_RANGES]
        raise InputError(f"expected pose_range from {names}, got {pose_range!r}")
    spec = POSE_RANGES[pose_range]
    # one coin per perturbation, all drawn first, so the ranges do not shift
    # the draws of the others
    on = rng.random(6) < 0.5
    lo, hi = spec["arm_abduction"] if on[0] else (18.0, 32.0)
    mean_abduction = rng.uniform(lo, hi)
    abduction = tuple(
        float(np.clip(mean_abduction + rng.normal(0, 3.0), 10.0, hi + 5.0)) for _ in range(2)
    )
    flexion = rng.uniform(*(spec["elbow_flexion"] if on[1] else (0.0, 8.0)), 2)
    feet = rng.uniform(*(spec["feet_apart"] if on[2] else (200.0, 400.0)))
    shrug = rng.uniform(*spec["shoulder_elevation"], 2) * on[3]
    head = rng.uniform(-1.0, 1.0, 2) * on[4] * [spec["head_tilt"], spec["head_turn"]]
    lean = rng.uniform(-1.0, 1.0) * on[5] * spec["lean"]
    return Pose(
        feet_apart=float(feet),
        arm_abduction=abduction,
        elbow_flexion=tuple(float(v) for v in flexion),
        yaw=float(rng.normal(0.0, 1.5)),
        shoulder_elevation=tuple(float(v) for v in shrug),
        head_tilt=float(head[0]),
        head_turn=float(head[1]),
        lean=float(lean),
    )


def _span_pose(rng, spec):
    """A pose with every parameter drawn in the spans ``spec`` (:data:`SPAN_RANGES`)."""
    hang = rng.random() < spec["hang"]
    lo, hi = spec["hang_abduction"] if hang else spec["arm_abduction"]
    mean_abduction = rng.uniform(lo, hi)
    # hanging arms hang alike (both hands reach the thighs); raised ones differ more
    spread, top = (1.0, hi) if hang else (3.0, hi + 5.0)
    abduction = np.clip(mean_abduction + rng.normal(0, spread, 2), 0.0, top)
    scale = [spec[k] for k in ("head_tilt", "head_turn", "lean")]
    tilt, turn, lean = rng.uniform(-1.0, 1.0, 3) * scale
    flexion = rng.uniform(*spec["hang_flexion" if hang else "elbow_flexion"], 2)
    return Pose(
        feet_apart=float(rng.uniform(*spec["feet_apart"])),
        arm_abduction=tuple(float(v) for v in abduction),
        elbow_flexion=tuple(float(v) for v in flexion),
        yaw=float(rng.normal(0.0, 1.5)),
        shoulder_elevation=tuple(float(v) for v in rng.uniform(*spec["shoulder_elevation"], 2)),
        head_tilt=float(tilt),
        head_turn=float(turn),
        lean=float(lean),
        protraction=tuple(float(v) for v in rng.uniform(*spec["protraction"], 2)),
        touch=bool(hang),
    )


@dataclasses.dataclass
class Body:
    """One posed body mesh.

    Attributes
    ----------
    vertices : (v, 3) float
        Mesh vertices, mm, CAESAR frame, floor at z = 0.
    faces : (f, 3) int
        Triangles.
    joints : dict of str to (3,) float
        Rig joint centres (bone heads), mm, same frame: ``"left_hip"`` etc.
        (see :data:`RIG_JOINTS`) plus every anny bone under its own label.
    stature : float
        Floor to the top of the head, mm.
    """

    vertices: np.ndarray
    faces: np.ndarray
    joints: dict
    stature: float


#: Rig joints recorded beside the landmarks: geomark marker-style name -> anny bone.
RIG_JOINTS = {
    "left_hip": "upperleg01.L",
    "right_hip": "upperleg01.R",
    "left_knee": "lowerleg01.L",
    "right_knee": "lowerleg01.R",
    "left_ankle": "foot.L",
    "right_ankle": "foot.R",
    "left_shoulder": "upperarm01.L",
    "right_shoulder": "upperarm01.R",
    "left_elbow": "lowerarm01.L",
    "right_elbow": "lowerarm01.R",
    "left_wrist": "wrist.L",
    "right_wrist": "wrist.R",
    "head": "head",
}


def make_body(phenotype, local_changes=None, pose=None):
    """Build one posed body mesh.

    Parameters
    ----------
    phenotype : dict of str to float
        Values in [0, 1] for :data:`PHENOTYPE_NAMES` (missing ones are 0.5).
    local_changes : dict of str to float, optional
        Values in [−LOCAL_RANGE, LOCAL_RANGE] for :data:`LOCAL_CHANGES`
        (missing ones are 0).
    pose : Pose, optional
        Default: :class:`Pose` ().

    Returns
    -------
    Body
    """
    torch = require("torch", "synth")
    model = body_model()
    pose = Pose() if pose is None else pose
    phen, local = shape_tensors(phenotype, local_changes)
    with torch.no_grad():
        out = posed_model(model, phen, local, [pose])
    vertices = out["vertices"][0].numpy() * 1000.0
    heads = out["joints"][0].numpy() * 1000.0
    floor = vertices[:, 2].min()
    vertices[:, 2] -= floor
    heads[:, 2] -= floor
    labels = model.bone_labels
    joints = {name: heads[labels.index(bone)] for name, bone in RIG_JOINTS.items()}
    joints.update({label: heads[i] for i, label in enumerate(labels)})
    return Body(
        vertices=vertices,
        faces=np.asarray(model.faces, dtype=np.int64),
        joints=joints,
        stature=float(vertices[:, 2].max()),
    )


def shape_tensors(phenotype, local_changes=None):
    """Phenotype (1, 6) and local-change (1, k) tensors from dicts, validated."""
    torch = require("torch", "synth")
    phenotype = dict(phenotype)
    local_changes = dict(local_changes or {})
    unknown = (set(phenotype) - set(PHENOTYPE_NAMES)) | (set(local_changes) - set(LOCAL_CHANGES))
    if unknown:
        raise InputError(
            f"expected shape parameters from {PHENOTYPE_NAMES + LOCAL_CHANGES}, "
            f"got unknown {sorted(unknown)}"
        )
    phen = [float(phenotype.get(name, 0.5)) for name in PHENOTYPE_NAMES]
    local = [float(local_changes.get(name, 0.0)) for name in LOCAL_CHANGES]
    if not all(0.0 <= v <= 1.0 for v in phen) or not all(abs(v) <= LOCAL_RANGE for v in local):
        raise InputError(
            f"expected phenotype values in [0, 1] and local changes in "
            f"[-{LOCAL_RANGE}, {LOCAL_RANGE}], got {phen} and {local}"
        )
    return (
        torch.tensor([phen], dtype=torch.float64),
        torch.tensor([local], dtype=torch.float64),
    )


@contextlib.contextmanager
def one_torch_thread():
    """Run torch on one thread.

    Sums then add up in one order, so a subject is bit-identical whatever the
    process or thread count (the fit accepts or rejects steps on comparisons
    that round-off could flip); and the fit's many small tensor operations run
    faster on one thread than on several competing for a busy machine.
    """
    torch = require("torch", "synth")

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def cache_dir():
    """The anny cache directory geomark uses (``$ANNY_CACHE_DIR`` or the default)."""
    return Path(os.environ.get(CACHE_ENV) or DEFAULT_CACHE_DIR)


@functools.lru_cache(maxsize=1)
def body_model():
    """The anny model geomark uses, built once per process.

    The first call on a machine builds anny's cache (about a minute, from the
    assets shipped in the anny wheel: no download). In geomark's default cache
    directory the intermediate files (~0.8 GB) are then deleted, keeping the
    compact model file (~60 MB) that is all geomark loads.
    """
    require("torch", "synth")
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    anny_paths = require("anny.paths", "synth")
    anny_paths.set_anny_cache_path(directory)
    anny = require("anny", "synth")
    # Plain linear blend skinning: anny's default tries NVIDIA Warp and warns
    # when it is absent.
    model = anny.Anny(local_changes=list(LOCAL_CHANGES), skinning_method="lbs")
    if directory == DEFAULT_CACHE_DIR:
        # Only geomark's own cache is trimmed: a shared $ANNY_CACHE_DIR may hold
        # files other anny users need.
        _trim_cache(directory)
    # anny orders its local changes its own way: remember where ours go.
    model._geomark_local_order = [list(model.local_change_labels).index(n) for n in LOCAL_CHANGES]
    return model


def _trim_cache(directory):
    """Delete anny's intermediate cache files once the compact model exists."""
    for version in directory.glob("v*"):
        if any(version.glob("build_compact_model_data_*.safetensors")):
            for stale in (*version.glob("load_data_*"), *version.glob("build_model_data_*")):
                stale.unlink(missing_ok=True)


def posed_model(model, phenotype, local_changes, poses, *, vertex_subset=None):
    """Differentiable forward pass: posed vertices and joints, metres.

    Parameters
    ----------
    model : anny model from :func:`body_model`
    phenotype : (b, 6) torch tensor
    local_changes : (b, k) torch tensor, in :data:`LOCAL_CHANGES` order
    poses : list of Pose, length b (or 1, shared)
    vertex_subset : (m,) int, optional
        Only pose these vertices (fast path for fitting).

    Returns
    -------
    dict
        ``vertices`` (b, v|m, 3) and ``joints`` (b, bones, 3) torch tensors,
        ``rest_vertices`` (b, v, 3) unposed (all vertices) when no subset.
    """
    torch = require("torch", "synth")
    coeffs = blend_coefficients(model, phenotype, local_changes)
    if vertex_subset is None:
        rest = model.get_rest_vertices(coeffs)
    else:
        idx = torch.as_tensor(vertex_subset)
        rest = model.template_vertices[idx] + torch.einsum(
            "bk,kvi->bvi", coeffs, model.blendshapes[:, idx]
        )
    transforms, bone_poses = bone_transforms(model, coeffs, poses)
    weights = model.dense_vertex_bone_weights
    if vertex_subset is not None:
        weights = weights[idx]
    blend = torch.einsum("nj,bjik->bnik", weights, transforms[..., :3, :])
    vertices = (blend[..., :3] * rest[..., None, :]).sum(-1) + blend[..., 3]
    out = {"vertices": vertices, "joints": bone_poses[..., :3, 3]}
    if vertex_subset is None:
        out["rest_vertices"] = rest
    return out


def bone_transforms(model, coeffs, poses):
    """Skinning transforms (b, bones, 4, 4) and posed bone frames of bodies.

    ``coeffs`` are their blend coefficients (:func:`blend_coefficients`),
    ``poses`` a list of :class:`Pose` or a :func:`pose_angles` dict.
    """
    torch = require("torch", "synth")
    kinematics = require("anny.utils.kinematics", "synth")
    rest_heads = model.template_bone_heads[None] + torch.einsum(
        "bk,kji->bji", coeffs, model.bone_heads_blendshapes
    )
    # With 'world-orient' kinematics the skinning transforms are [G | t]: G is
    # the world rotation we give each bone and the rest bone orientations
    # cancel out, so they are left as identity (and need no gradient).
    eye = torch.eye(4, dtype=rest_heads.dtype)
    rest_poses = eye.expand(rest_heads.shape[:2] + (4, 4)).clone()
    rest_poses[..., :3, 3] = rest_heads
    delta = rest_poses.clone()
    delta[..., :3, :3] = _world_rotations(model, rest_heads, poses)
    return kinematics.forward_kinematic(
        (model.kinematic_chain_levels, model.kinematic_chain_indices),
        rest_poses,
        delta,
        "world-orient",
    )


def blend_coefficients(model, phenotype, local_changes):
    """anny blend-shape coefficients (b, k) for phenotypes and our local changes.

    The same as anny's own computation, vectorised over the local changes
    (anny loops over them in Python, which dominates the fit's time).
    """
    torch = require("torch", "synth")
    weights = _phenotype_weights(torch, model, phenotype)
    if model.phenotype_blendshape_projection is not None:
        weights = weights @ model.phenotype_blendshape_projection
    local = torch.zeros(
        (local_changes.shape[0], len(model.local_change_labels)), dtype=local_changes.dtype
    )
    local[:, model._geomark_local_order] = local_changes
    # Each local change is a (positive, negative) pair of blend shapes.
    pairs = torch.stack([local * (local >= 0), -local * (local <= 0)], dim=-1)
    return torch.cat([weights, pairs.reshape(local.shape[0], -1)], dim=1)


def _phenotype_weights(torch, model, phenotype):
    """Weights of anny's phenotype blend shapes (its own rule: each blend shape
    is a product of one interpolation coefficient per phenotype it belongs to).

    The product is taken one factor at a time: ``torch.prod`` over factors that
    are often exactly 0 has a very slow backward pass.
    """
    interpolation = require("anny.utils.interpolation", "synth")
    model_data = require("anny.models.model_data", "synth")
    b = phenotype.shape[0]
    factors = []
    for feature, variations in model_data.PHENOTYPE_VARIATIONS.items():
        if feature == "race":
            # Race values all at anny's default 0.5: equal thirds.
            factors.append(phenotype.new_full((b, len(variations)), 1.0 / len(variations)))
            continue
        if feature in model.phenotype_labels:
            value = phenotype[:, model.phenotype_labels.index(feature)]
        else:
            value = phenotype.new_full((b,), 0.5)
        factors.append(
            interpolation.linear_interpolation_coefficients(
                value, model.anchors[feature], extrapolate=model.extrapolate_phenotypes
            )
        )
    factors = torch.cat(factors, dim=1)
    mask = model.stacked_phenotype_blend_shapes_mask
    weights = phenotype.new_ones((b, mask.shape[0]))
    for j in range(mask.shape[1]):
        used = mask[:, j] > 0
        if used.any():
            weights = weights * torch.where(used, factors[:, j : j + 1], 1.0)
    return weights


#: The pose angles :func:`pose_angles` returns and :func:`_world_rotations`
#: reads: per body (b,) tensors; the sided ones are (left, right) pairs.
#: ``feet_half`` is half the ankle-centre distance in metres, the rest radians.
POSE_ANGLES = (
    "feet_half",
    "abduction",
    "flexion",
    "elevation",
    "protraction",
    "yaw",
    "head_tilt",
    "head_turn",
    "lean",
)

#: The sided pose angles (each a (left, right) pair of tensors).
SIDED_ANGLES = ("abduction", "flexion", "elevation", "protraction")


def pose_angles(poses, dtype=None):
    """The pose angles of :data:`POSE_ANGLES` as tensors, from :class:`Pose` s.

    :func:`posed_model` takes either a list of poses or this dict, whose
    tensors may require gradients: the pose is then differentiable (the
    model fit of :mod:`geomark.fit` optimises it).

    Parameters
    ----------
    poses : list of Pose
    dtype : torch dtype, optional
        Default float64.

    Returns
    -------
    dict of str to (b,) tensor, or to a (left, right) tuple of them
        Radians, and metres for ``feet_half``. A side's ``protraction`` is
        None when no pose protracts it (the rotation is then skipped, as it
        always was).
    """
    torch = require("torch", "synth")
    dtype = torch.float64 if dtype is None else dtype

    def tensor(values):
        return torch.tensor(values, dtype=dtype)

    def radians(name, k=None):
        return tensor(
            [np.radians(getattr(p, name) if k is None else getattr(p, name)[k]) for p in poses]
        )

    return {
        "feet_half": tensor([p.feet_apart / 2000.0 for p in poses]),
        "abduction": tuple(radians("arm_abduction", k) for k in range(2)),
        "flexion": tuple(radians("elbow_flexion", k) for k in range(2)),
        "elevation": tuple(radians("shoulder_elevation", k) for k in range(2)),
        "protraction": tuple(
            radians("protraction", k) if any(p.protraction[k] for p in poses) else None
            for k in range(2)
        ),
        "yaw": radians("yaw"),
        "head_tilt": radians("head_tilt"),
        "head_turn": radians("head_turn"),
        "lean": radians("lean"),
    }


def _world_rotations(model, rest_heads, poses):
    """(b, bones, 3, 3) world rotation of every bone for the standing poses.

    Each bone's rotation is applied about its own head and the heads follow
    their parents ('world-orient' kinematics), so a subtree given one rotation
    moves rigidly. The rotations are computed from the subject's own rest
    skeleton (anny's A-pose), so the pose angles hold for every body shape.
    ``poses`` is a list of :class:`Pose` or a dict of :func:`pose_angles`
    (differentiable in the angles).
    """
    torch = require("torch", "synth")
    roma = require("roma", "synth")
    labels = model.bone_labels
    index = labels.index
    b = rest_heads.shape[0]
    heads = rest_heads.detach()
    dtype = heads.dtype
    if not isinstance(poses, dict):
        if len(poses) == 1 and b > 1:
            poses = list(poses) * b
        if len(poses) != b:
            raise InputError(f"expected one pose per body ({b}), got {len(poses)}")
        poses = pose_angles(poses, dtype)
    angles = _broadcast_angles(torch, poses, b)
    world = torch.eye(3, dtype=dtype).expand(b, len(labels), 3, 3).clone()
    subtrees = _subtree_indices(model)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        k = 0 if side == "L" else 1
        # Legs: rotate each leg about the antero-posterior axis at the hip so
        # the ankles are feet_apart/2 from the midline; the foot counter-rotates
        # to stay flat on the floor.
        hip, ankle = heads[:, index(f"upperleg01.{side}")], heads[:, index(f"foot.{side}")]
        leg = ankle - hip
        half = angles["feet_half"]
        length = torch.sqrt(leg[:, 0] ** 2 + leg[:, 2] ** 2)
        now = torch.atan2(sign * leg[:, 0], -leg[:, 2])
        target = torch.asin(torch.clamp((half - sign * hip[:, 0]) / length, -0.9, 0.9))
        leg_rot = _axis_angle(torch, roma, [0.0, 1.0, 0.0], sign * (now - target))
        world[:, subtrees[f"upperleg01.{side}"]] = leg_rot[:, None]
        world[:, subtrees[f"foot.{side}"]] = torch.eye(3, dtype=dtype)
        # Arms: straighten the elbow, bring the arm to its abduction angle in
        # the coronal plane, keep the epicondyle axis medio-lateral (humerus in
        # neutral rotation) and turn the forearm so the thumb points forward:
        # palms facing the thighs.
        shoulder = heads[:, index(f"upperarm01.{side}")]
        elbow = heads[:, index(f"lowerarm01.{side}")]
        wrist = heads[:, index(f"wrist.{side}")]
        upper = _unit(torch, elbow - shoulder)
        fore = _unit(torch, wrist - elbow)
        abduction = angles["abduction"][k]
        flexion = angles["flexion"][k]
        target = torch.stack(
            [sign * torch.sin(abduction), torch.zeros_like(abduction), -torch.cos(abduction)], -1
        )
        swing = _rotation_between(torch, roma, upper, target)
        flex_axis = _unit(torch, torch.linalg.cross(upper, fore))
        forward = torch.tensor([0.0, -1.0, 0.0], dtype=dtype).expand_as(target)
        axis_now = (swing @ flex_axis[..., None])[..., 0]
        # Flexing a straight arm forwards turns it about target x forward.
        axis_wanted = torch.linalg.cross(target, forward)
        twist = _twist_to(torch, roma, target, axis_now, axis_wanted)
        arm_rot = twist @ swing
        straighten = _rotation_between(torch, roma, fore, upper)
        # A little residual flexion about the (rest) epicondyle axis, forwards.
        bend = roma.rotvec_to_rotmat(flexion[:, None] * flex_axis)
        fore_rot = arm_rot @ bend @ straighten
        thumb = heads[:, index(f"finger1-2.{side}")] - heads[:, index(f"metacarpal3.{side}")]
        thumb_now = (fore_rot @ thumb[..., None])[..., 0]
        fore_axis = (fore_rot @ fore[..., None])[..., 0]
        pronate = _twist_to(torch, roma, fore_axis, thumb_now, forward)
        half_pronate = roma.rotmat_to_rotvec(pronate) / 2
        world[:, subtrees[f"upperarm01.{side}"]] = arm_rot[:, None]
        half_rot = roma.rotvec_to_rotmat(half_pronate) @ fore_rot
        world[:, subtrees[f"lowerarm01.{side}"]] = half_rot[:, None]
        world[:, subtrees[f"lowerarm02.{side}"]] = (pronate @ fore_rot)[:, None]
        # Shrug: the clavicle turns up about its medial end; the arm bones keep
        # their world orientation, so the arm moves up without turning.
        elevation = angles["elevation"][k]
        shrug = _axis_angle(torch, roma, [0.0, 1.0, 0.0], -sign * elevation)
        if angles["protraction"][k] is not None:
            # protraction: the lateral end of the clavicle comes forwards (−y)
            angle = angles["protraction"][k]
            shrug = shrug @ _axis_angle(torch, roma, [0.0, 0.0, 1.0], -sign * angle)
        world[:, [index(f"clavicle.{side}"), index(f"shoulder01.{side}")]] = shrug[:, None]

    # Head: tilt (about the antero-posterior axis) then turn, rigidly about
    # the neck's base; then the lean turns everything above the pelvis.
    head_rot = _axis_angle(torch, roma, [0.0, 0.0, 1.0], angles["head_turn"]) @ _axis_angle(
        torch, roma, [0.0, 1.0, 0.0], angles["head_tilt"]
    )
    world[:, subtrees["neck02"]] = head_rot[:, None]
    lean_rot = _axis_angle(torch, roma, [0.0, 1.0, 0.0], angles["lean"])
    upper_body = subtrees["spine05"]
    world[:, upper_body] = lean_rot[:, None] @ world[:, upper_body]
    yaw_rot = _axis_angle(torch, roma, [0.0, 0.0, 1.0], angles["yaw"])
    return yaw_rot[:, None] @ world


def _broadcast_angles(torch, angles, b):
    """The angles of a :func:`pose_angles` dict, each (b,) (one shared pose is repeated)."""
    missing = [name for name in POSE_ANGLES if name not in angles]
    if missing:
        raise InputError(f"expected pose angles {POSE_ANGLES}, got {sorted(angles)}")

    def grow(value):
        if value is None:
            return None
        value = torch.as_tensor(value)
        if value.ndim != 1 or value.shape[0] not in (1, b):
            raise InputError(f"expected pose angles of shape ({b},), got {tuple(value.shape)}")
        return value.expand(b)

    return {
        name: tuple(grow(v) for v in angles[name]) if name in SIDED_ANGLES else grow(angles[name])
        for name in POSE_ANGLES
    }


def _subtree_indices(model):
    """dict of bone label to the bone indices of its subtree (itself first)."""
    members = _subtree_members(tuple(int(p) for p in model.bone_parents))
    return {label: list(m) for label, m in zip(model.bone_labels, members)}


@functools.lru_cache(maxsize=4)
def _subtree_members(parents):
    """Per bone (index), the indices of its subtree, itself first, depth first;
    cached, as every pose of the model fit asks for them."""
    children = {i: [] for i in range(len(parents))}
    for child, parent in enumerate(parents):
        if child > 0:
            children[parent].append(child)
    out = []
    for i in range(len(parents)):
        stack, members = [i], []
        while stack:
            j = stack.pop()
            members.append(j)
            stack.extend(children[j])
        out.append(tuple(members))
    return tuple(out)


def _subtrees(model):
    """dict of bone label to the labels of its subtree (itself first)."""
    labels = model.bone_labels
    return {label: [labels[j] for j in m] for label, m in _subtree_indices(model).items()}


def _unit(torch, v):
    return v / torch.linalg.norm(v, dim=-1, keepdim=True)


def _axis_angle(torch, roma, axis, angle):
    axis = torch.tensor(axis, dtype=angle.dtype)
    return roma.rotvec_to_rotmat(angle[:, None] * axis)


def _rotation_between(torch, roma, a, b):
    """Smallest rotation taking unit vectors a to b (batched)."""
    axis = torch.linalg.cross(a, b)
    sin = torch.linalg.norm(axis, dim=-1, keepdim=True)
    cos = (a * b).sum(-1, keepdim=True)
    angle = torch.atan2(sin, cos)
    return roma.rotvec_to_rotmat(axis / torch.clamp(sin, min=1e-12) * angle)


def _twist_to(torch, roma, axis, v, target):
    """Rotation about ``axis`` taking the part of ``v`` orthogonal to it towards ``target``."""
    axis = _unit(torch, axis)

    def flat(u):
        return _unit(torch, u - (u * axis).sum(-1, keepdim=True) * axis)

    a, b = flat(v), flat(target)
    angle = torch.atan2((torch.linalg.cross(a, b) * axis).sum(-1), (a * b).sum(-1))
    return roma.rotvec_to_rotmat(angle[:, None] * axis)
