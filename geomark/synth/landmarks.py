"""CAESAR landmarks as fixed vertices of the anny template.

Each landmark the truth markers need (thesis §2.4.2) is one vertex of the
body model, chosen once on a reference body in anny's rest pose by a
documented anatomical rule (below). Being vertices, they follow every body
shape and pose, as a CAESAR landmark sticker follows the subject's skin.

Rules (stated for the left side; the right side is the mirror vertex x → −x):

- **Lateral / Medial Malleolus**: the ankle joint is anny's ``foot`` bone head.
  Among the skin vertices within 25 mm of the joint height and 30 mm of it
  front to back, the most lateral vertex, 8 mm below the joint (the lateral
  malleolus sits lower than the medial one), and the most medial one, 4 mm
  above it.
- **Femoral Lateral / Medial Epicn**: the knee joint is the ``lowerleg01``
  head. Among vertices within 20 mm of its height and 35 mm of it front to
  back, the most lateral and the most medial.
- **ASIS**: the front of the pelvis 45–65 mm above the rig's hip joint
  (``upperleg01`` head, which anny puts near the greater trochanter, wider
  than the anatomical joint), 90–105 % of that joint's distance from the
  midline out: the most anterior vertex there (the Bell et al. hip centre
  from these lands 0.36·PW from the midline, as in real pelves).
- **PSIS**: the dimples of the low back, 30–70 mm from the midline, 5–45 mm
  above the ASIS (the pelvis tilts forwards ~10° when standing): the most posterior vertex there.
- **Humeral Lateral / Medial Epicn**: the elbow is the ``lowerarm01`` head;
  the epicondyle axis is the elbow's flexion axis (normal to the upper arm and
  the flexed forearm of the rest pose). Among the humerus' vertices from
  25 mm above to 5 mm below the joint along the upper arm, the extremes along
  that axis.
- **Radial / Ulnar Styloid**: the wrist is the ``wrist`` head. Among vertices
  within 12 mm of it along the forearm, the extremes along the thumb direction
  (from the middle metacarpal towards the thumb) on the thumb side (radius)
  and the little-finger side (ulna).
- **Acromion**: the highest vertex within 25 mm (horizontally) of a point 10 mm
  lateral of the shoulder joint (``upperarm01`` head): the top of the shoulder.
- **Tragion**: the ear is the head's most lateral part (vertices beyond 85 %
  of the head's half breadth); at the ear's mid height (±8 mm), its most
  anterior vertex: the notch in front of the ear canal.

Three more CAESAR landmarks, written to the .lnd files too; the first two
are used to fit ANSUR II measurements (:mod:`geomark.synth.population`):

- **Radiale**: the most lateral vertex 10–30 mm distal of the elbow along the
  upper arm's direction (the head of the radius).
- **Trochanterion**: the most lateral vertex of the thigh within 30 mm below
  to 10 mm above the hip joint.
- **Iliocristale**: the most lateral vertex of the trunk 100–160 mm above the
  hip joint (the side of the waist over the iliac crest).
"""

from __future__ import annotations

import functools

import numpy as np

from ..errors import GeomarkError, require

#: The CAESAR landmarks the 13 truth markers need, without side prefix.
SIDED_LANDMARKS = (
    "Lateral Malleolus",
    "Medial Malleolus",
    "Femoral Lateral Epicn",
    "Femoral Medial Epicn",
    "ASIS",
    "PSIS",
    "Humeral Lateral Epicn",
    "Humeral Medial Epicn",
    "Radial Styloid",
    "Ulnar Styloid",
    "Acromion",
    "Tragion",
)

#: Further CAESAR landmarks (the ANSUR II fit uses Radiale and Trochanterion).
FIT_LANDMARKS = ("Radiale", "Trochanterion", "Iliocristale")

SIDE_PREFIX = {"L": "Lt.", "R": "Rt."}


def landmark_names():
    """All landmark names the synthetic subjects carry (both sides)."""
    return [
        f"{SIDE_PREFIX[s]} {name}" for name in SIDED_LANDMARKS + FIT_LANDMARKS for s in ("R", "L")
    ]


@functools.lru_cache(maxsize=1)
def landmark_vertices():
    """dict of landmark name to its template vertex index.

    Computed once from the reference body (all phenotypes 0.5, adult age, no
    local change) in anny's rest pose with the rules of this module.
    """
    rest, heads, labels, dominant = _reference_body()
    out = {}
    for side in ("L", "R"):
        chosen = _side_landmarks(rest, heads, labels, dominant, side)
        out.update({f"{SIDE_PREFIX[side]} {name}": int(i) for name, i in chosen.items()})
    return out


@functools.lru_cache(maxsize=1)
def reference_regions():
    """Vertex index sets of the reference body used for heights.

    ``"sole"``: vertices within 12 mm of the lowest one (both soles);
    ``"crown"``: vertices within 20 mm of the highest one (top of the head).
    """
    rest = _reference_body()[0]
    z = rest[:, 2]
    return {
        "sole": np.flatnonzero(z < z.min() + 0.012),
        "crown": np.flatnonzero(z > z.max() - 0.02),
    }


@functools.lru_cache(maxsize=1)
def _reference_body():
    """Rest vertices, bone heads (metres), bone labels and each vertex' main bone."""
    torch = require("torch", "synth")
    from .body import body_model, shape_tensors

    model = body_model()
    phen, _ = shape_tensors({"age": 0.8})
    with torch.no_grad():
        coeffs = model._get_phenotype_blendshape_coefficients(
            phen,
            torch.zeros((1, len(model.local_change_labels)), dtype=phen.dtype),
            torch.zeros((1, 0), dtype=phen.dtype),
        )
        rest = model.get_rest_vertices(coeffs)[0].numpy()
        heads = (
            model.template_bone_heads
            + torch.einsum("k,kji->ji", coeffs[0], model.bone_heads_blendshapes)
        ).numpy()
        weights = model.dense_vertex_bone_weights.numpy()
    labels = list(model.bone_labels)
    dominant = np.array(labels, dtype=object)[weights.argmax(1)]
    return rest, heads, labels, dominant


def _side_landmarks(v, heads, labels, dominant, side):
    """The rules of the module docstring for one side (sign +1 left, −1 right)."""
    s = 1.0 if side == "L" else -1.0
    h = {
        name: heads[labels.index(f"{name}.{side}")]
        for name in (
            "foot",
            "lowerleg01",
            "upperleg01",
            "lowerarm01",
            "upperarm01",
            "wrist",
            "metacarpal3",
            "finger1-2",
        )
    }
    head_bone = heads[labels.index("head")]
    lateral = s * v[:, 0]

    def bones(*names):
        return np.isin(dominant, [f"{n}.{side}" for n in names])

    out = {}
    ankle = h["foot"]
    near = (np.abs(v[:, 2] - ankle[2]) < 0.025) & (np.abs(v[:, 1] - ankle[1]) < 0.03)
    near &= bones("lowerleg02", "lowerleg01", "foot")
    out["Lateral Malleolus"] = _best(near, lateral - 2.0 * np.abs(v[:, 2] - (ankle[2] - 0.008)))
    out["Medial Malleolus"] = _best(
        near & (lateral > 0.0), -lateral - 2.0 * np.abs(v[:, 2] - (ankle[2] + 0.004))
    )
    knee = h["lowerleg01"]
    near = (np.abs(v[:, 2] - knee[2]) < 0.02) & (np.abs(v[:, 1] - knee[1]) < 0.035)
    near &= bones("upperleg01", "upperleg02", "lowerleg01", "lowerleg02") & (lateral > 0.0)
    out["Femoral Lateral Epicn"] = _best(near, lateral)
    out["Femoral Medial Epicn"] = _best(near, -lateral)
    hip = h["upperleg01"]
    band = (v[:, 2] > hip[2] + 0.045) & (v[:, 2] < hip[2] + 0.065)
    asis = band & (lateral > 0.9 * s * hip[0]) & (lateral < 1.05 * s * hip[0])
    out["ASIS"] = _best(asis, -v[:, 1])
    asis_z = v[out["ASIS"], 2]
    psis = (v[:, 2] > asis_z + 0.005) & (v[:, 2] < asis_z + 0.045)
    psis &= (lateral > 0.03) & (lateral < 0.07) & (v[:, 1] > v[out["ASIS"], 1])
    out["PSIS"] = _best(psis, v[:, 1])
    elbow, shoulder, wrist = h["lowerarm01"], h["upperarm01"], h["wrist"]
    upper = _unit(elbow - shoulder)
    fore = _unit(wrist - elbow)
    axis = _unit(np.cross(upper, fore))
    axis *= np.sign(s * axis[0])  # points laterally
    along = (v - elbow) @ upper
    arm = bones("upperarm01", "upperarm02", "lowerarm01", "lowerarm02")
    humerus = bones("upperarm01", "upperarm02")
    near = humerus & (along > -0.025) & (along < 0.005)
    across = (v - elbow) @ axis
    out["Humeral Lateral Epicn"] = _best(near, across)
    out["Humeral Medial Epicn"] = _best(near, -across)
    radiale = arm & (along > 0.01) & (along < 0.03)
    out["Radiale"] = _best(radiale, across)
    thumb = h["finger1-2"] - h["metacarpal3"]
    thumb = _unit(thumb - (thumb @ fore) * fore)
    along = (v - wrist) @ fore
    near = bones("lowerarm02", "wrist", "lowerarm01") & (np.abs(along) < 0.012)
    across = (v - wrist) @ thumb
    out["Radial Styloid"] = _best(near, across)
    out["Ulnar Styloid"] = _best(near, -across)
    top = shoulder + np.array([s * 0.01, 0.0, 0.0])
    near = np.hypot(v[:, 0] - top[0], v[:, 1] - top[1]) < 0.025
    near &= v[:, 2] < shoulder[2] + 0.1
    out["Acromion"] = _best(near, v[:, 2])
    head = (dominant == "head") & (v[:, 2] > head_bone[2] - 0.05)
    half = np.max(np.abs(v[head, 0]))
    ear = head & (lateral > 0.85 * half)
    mid = 0.5 * (v[ear, 2].min() + v[ear, 2].max())
    out["Tragion"] = _best(ear & (np.abs(v[:, 2] - mid) < 0.008), -v[:, 1])
    thigh = bones("upperleg01", "upperleg02", "pelvis")
    troch = thigh & (v[:, 2] > hip[2] - 0.03) & (v[:, 2] < hip[2] + 0.01)
    out["Trochanterion"] = _best(troch, lateral)
    trunk = np.isin(dominant, ["spine05", "spine04", "spine03", "root", f"pelvis.{side}"])
    crest = trunk & (v[:, 2] > hip[2] + 0.10) & (v[:, 2] < hip[2] + 0.16)
    out["Iliocristale"] = _best(crest, lateral)
    return out


def _best(mask, score):
    """Index of the highest ``score`` among ``mask``."""
    candidates = np.flatnonzero(mask)
    if candidates.size == 0:  # pragma: no cover - the template is fixed
        raise GeomarkError("a landmark rule selected no vertex of the anny template")
    return int(candidates[np.argmax(score[candidates])])


def _unit(v):
    return v / np.linalg.norm(v)
