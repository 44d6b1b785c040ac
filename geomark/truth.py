"""Truth markers from CAESAR-style landmarks (thesis §2.4.2).

Each of the 13 markers is computed from the landmarks that define it:
midpoints of landmark pairs, the hip joint centre by the pelvic-frame method
(thesis eqs. 12–19, after Bell et al.), the shoulder joint centre by the
acromion offset (Rab et al. 2002).
"""

from __future__ import annotations

import numpy as np

from .errors import LandmarkError
from .io import Landmarks
from .markers import MARKER_NAMES, MarkerSet

SIDES = {"left": "Lt.", "right": "Rt."}

#: Landmark pairs whose midpoint is the marker (thesis §2.4.2).
MIDPOINT_LANDMARKS = {
    "ankle": ("Lateral Malleolus", "Medial Malleolus"),
    "knee": ("Femoral Lateral Epicn", "Femoral Medial Epicn"),
    "wrist": ("Radial Styloid", "Ulnar Styloid"),
    "elbow": ("Humeral Lateral Epicn", "Humeral Medial Epicn"),
}

#: Hip joint centre in the pelvic frame, as fractions of the pelvic width PW
#: (distance between the ASISs), measured from the ASIS midpoint (thesis eq. 16;
#: its −0.22 is posterior in its own axis convention, here the posterior axis
#: points from the ASIS midpoint towards the PSIS midpoint, so +0.22).
HIP_LATERAL, HIP_POSTERIOR, HIP_INFERIOR = 0.36, 0.22, 0.30

#: Shoulder joint centre: acromion moved straight down by this fraction of the
#: acromion – humeral lateral epicondyle distance (Rab et al. 2002).
SHOULDER_DROP = 0.17


def truth_markers(landmarks, *, scan=""):
    """The 13 truth markers of DESIGN.md from a subject's landmarks.

    Parameters
    ----------
    landmarks : Landmarks or dict of str to (3,) float
        Landmarks in mm in the CAESAR frame (z up), keyed by CAESAR name.
    scan : str, optional
        Name recorded in the returned marker set.

    Returns
    -------
    MarkerSet
        ``method="truth"``, units mm.

    Raises
    ------
    LandmarkError
        Naming every landmark that is needed but missing (or not finite), and
        the marker it is needed for; or when ``landmarks`` is not a mapping.

    Examples
    --------
    >>> from geomark.truth import hip_joint_centres
    >>> left, right = hip_joint_centres([100, 0, 0], [-100, 0, 0], [0, 100, 0])
    >>> [round(v) for v in left]
    [72, 44, -60]
    """
    if not isinstance(landmarks, Landmarks):
        landmarks = Landmarks(landmarks)  # checks it is a mapping of finite (3,) values
    _check_required(landmarks)
    get = landmarks.points.__getitem__
    markers = {}
    for side, prefix in SIDES.items():
        for joint, pair in MIDPOINT_LANDMARKS.items():
            a, b = (get(f"{prefix} {name}") for name in pair)
            markers[f"{side}_{joint}"] = (a + b) / 2
        markers[f"{side}_shoulder"] = shoulder_joint_centre(
            get(f"{prefix} Acromion"), get(f"{prefix} Humeral Lateral Epicn")
        )
    psis_mid = (get("Lt. PSIS") + get("Rt. PSIS")) / 2
    markers["left_hip"], markers["right_hip"] = hip_joint_centres(
        get("Lt. ASIS"), get("Rt. ASIS"), psis_mid
    )
    markers["head"] = (get("Lt. Tragion") + get("Rt. Tragion")) / 2
    return MarkerSet(markers, units="mm", method="truth", scan=scan or landmarks.subject_id)


def required_landmarks():
    """dict of marker name to the CAESAR landmark names it needs."""
    needs = {}
    for side, prefix in SIDES.items():
        for joint, pair in MIDPOINT_LANDMARKS.items():
            needs[f"{side}_{joint}"] = [f"{prefix} {name}" for name in pair]
        needs[f"{side}_shoulder"] = [f"{prefix} Acromion", f"{prefix} Humeral Lateral Epicn"]
        needs[f"{side}_hip"] = ["Lt. ASIS", "Rt. ASIS", "Lt. PSIS", "Rt. PSIS"]
    needs["head"] = ["Lt. Tragion", "Rt. Tragion"]
    return {name: needs[name] for name in MARKER_NAMES}


def hip_joint_centres(asis_left, asis_right, psis_mid):
    """Left and right hip joint centres by the pelvic-frame method.

    Parameters
    ----------
    asis_left, asis_right : (3,) float
        Left and right anterior superior iliac spines.
    psis_mid : (3,) float
        Midpoint of the two posterior superior iliac spines.

    Returns
    -------
    left, right : (3,) float

    Notes
    -----
    The pelvic frame is built from the landmarks alone, so it holds in any
    orientation of the subject:

    - lateral ``l``: unit vector from the right ASIS to the left ASIS;
    - posterior ``p``: the part of (PSIS midpoint − ASIS midpoint) orthogonal
      to ``l``, normalised;
    - inferior ``i = p × l``. In the CAESAR frame (x left, y back, z up)
      ``l = +x``, ``p = +y`` and ``p × l = −z``: downwards, as it must be.

    Each centre is the ASIS midpoint + 0.22·PW·p + 0.30·PW·i ± 0.36·PW·l,
    ``+`` for the left hip; PW is the ASIS distance.
    """
    asis_left, asis_right, psis_mid = (
        np.asarray(v, dtype=np.float64) for v in (asis_left, asis_right, psis_mid)
    )
    origin = (asis_left + asis_right) / 2
    pelvic_width = np.linalg.norm(asis_left - asis_right)
    if pelvic_width == 0:
        raise LandmarkError("expected distinct left and right ASIS, got the same point")
    lateral = (asis_left - asis_right) / pelvic_width
    back = psis_mid - origin
    back = back - back.dot(lateral) * lateral
    if np.linalg.norm(back) == 0:
        raise LandmarkError("expected the PSIS midpoint behind the ASIS line, got it on that line")
    posterior = back / np.linalg.norm(back)
    inferior = np.cross(posterior, lateral)
    centre = origin + pelvic_width * (HIP_POSTERIOR * posterior + HIP_INFERIOR * inferior)
    offset = HIP_LATERAL * pelvic_width * lateral
    return centre + offset, centre - offset


def shoulder_joint_centre(acromion, humeral_lateral_epicondyle):
    """Acromion moved straight down (−z) by 17 % of the acromion–elbow distance."""
    acromion = np.asarray(acromion, dtype=np.float64)
    drop = SHOULDER_DROP * np.linalg.norm(acromion - np.asarray(humeral_lateral_epicondyle, float))
    return acromion - np.array([0.0, 0.0, drop])


def _check_required(landmarks):
    # Landmarks are checked finite when built; their points may be changed since,
    # and a NaN landmark would give a null marker instead of an error.
    absent, bad = {}, {}
    for marker, names in required_landmarks().items():
        for name in names:
            value = landmarks.points.get(name)
            if value is None:
                absent.setdefault(name, []).append(marker)
            elif not np.isfinite(np.asarray(value, dtype=np.float64)).all():
                bad.setdefault(name, []).append(marker)
    for problems, what in ((absent, "missing"), (bad, "not finite")):
        if problems:
            details = "; ".join(f"{name} (for {', '.join(m)})" for name, m in problems.items())
            raise LandmarkError(f"expected the landmarks the truth markers need, {what}: {details}")
