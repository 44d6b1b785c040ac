"""The parameters of the labelling rules: one frozen :class:`LabelRules`, and presets.

Every rule of :mod:`geomark.label` reads its choices from one
:class:`LabelRules`, passed down unchanged from the estimator to the rule.
Two presets are named in :data:`PRESETS`:

* ``"thesis"`` (:data:`THESIS_RULES`, method ``maier2011``): thesis §3.3.4 -
  the SOM's nodes place the markers: ankles at the legs' lowest nodes,
  knees and hips at the mean of the two nodes nearest the searched heights
  (per leg, per side), the hips' lateral position on the ankle-knee line,
  three nodes per arm (shoulder, elbow, wrist) and the head's nodes, each
  centred on the medial axis. The thesis searches the knees and hips at
  "x = 0.25" and "x = 0.45" of its scaled space; those lines fall on the
  joints (the knee at 0.285 of stature, Drillis & Contini 1966; the hip
  joint centre at 0.52) only if its unit is about 1.14 statures - e.g.
  millimetres over 2000 for the CAESAR subjects' ~1.75 m - so in geomark's
  space (feet at 0, vertex at 1) they are 0.25 x 1.14 = 0.285 and
  0.45 x 1.14 = 0.515. Taken as fractions of stature they would lie ~60
  and ~120 mm below the joints;
* ``"geomark"`` (:data:`GEOMARK_RULES`, the defaults, method ``skeleton``):
  the markers from the medial axis and the hull, the SOM not read - knees
  and hips at their mean heights 0.285 and 0.52 (0.288 and 0.519 measured
  on 40 geomark.synth calibration subjects with landmark truth), hips from
  the pelvis' width rather than the feet's spread; ankles, head,
  shoulders, elbows and wrists from the medial axis rather than single
  nodes.
"""

from __future__ import annotations

import dataclasses
import math
import numbers

import numpy as np

from ..errors import InputError


@dataclasses.dataclass(frozen=True)
class LabelRules:
    """How the 13 markers are placed from the skeleton, the hull and the centres.

    Parameters
    ----------
    knee_height, hip_height : float
        Normalised heights the knees and hips are searched at (thesis §3.3.4:
        0.25 and 0.45 of its scaled space, 0.285 and 0.515 of stature; see
        the module's notes), in (0, 1).
    ankle_height : float or None
        Ankles on the leg's skeleton at this normalised height (the lateral
        malleolus lies at 0.039 of stature, Drillis & Contini 1966); None for
        the thesis' lowest centre of each leg.
    leg_candidates : {"skeleton", "som"}
        Points averaged for the knee and hip: the leg's skeleton nodes (dense,
        so the searched height is met closely) or, literally as in the
        thesis, the segmenter's centres on the leg (two or three per leg).
    hip_rule : {"ankle_knee", "width"}
        The hips' lateral position: on the ankle-knee line (thesis §3.3.4)
        or a fraction of the body's width at hip height.
    arm_rule : {"proportions", "som"}
        Elbows and wrists at the segment proportions along the arm from the
        shoulder to the hand's tip, or, as in the thesis, from the three
        centres of the arm.
    arm_extension : float
        Length (normalised, >= 0) by which an arm's skeleton is extended past
        the armpit to reach the shoulder's centres
        (:func:`geomark.label.arms.arm_joints`).
    head_offset : float or None
        Head this far below the vertex on the skeleton, in [0, 1); None for
        the thesis' mean of the two highest centres.
    shoulder_rule : {"axis", "width", "som"}
        Shoulders where the arm's axis, followed up, leaves the top of the
        shoulder; at a fraction of the shoulders' width; or, as in the
        thesis, at the arm's top centre.
    min_limb_length : float
        Skeleton limbs shorter than this (normalised, >= 0) are spurs
        (:meth:`geomark.shape.SkeletonGraph.limbs`).

    Raises
    ------
    InputError
        A value out of its range or not one of its choices.

    Examples
    --------
    >>> LabelRules(knee_height=0.25).hip_rule
    'width'
    >>> LabelRules(knee_height=2.0)
    Traceback (most recent call last):
    ...
    geomark.errors.InputError: expected knee_height in (0, 1), got 2.0
    """

    knee_height: float = 0.285
    hip_height: float = 0.52
    ankle_height: float | None = 0.039
    leg_candidates: str = "skeleton"
    hip_rule: str = "width"
    arm_rule: str = "proportions"
    arm_extension: float = 0.12
    head_offset: float | None = 0.07
    shoulder_rule: str = "axis"
    min_limb_length: float = 0.03

    def __post_init__(self):
        for name in ("knee_height", "hip_height", "ankle_height"):
            if name != "ankle_height" or self.ankle_height is not None:
                check_number(getattr(self, name), name, 0, 1, open_low=True, open_high=True)
        if self.head_offset is not None:
            check_number(self.head_offset, "head_offset", 0, 1, open_high=True)
        for name in ("arm_extension", "min_limb_length"):
            check_number(getattr(self, name), name, 0, math.inf, open_high=True)
        for name, choices in _CHOICES.items():
            value = getattr(self, name)
            if not isinstance(value, str) or value not in choices:
                raise InputError(
                    f"expected {name} one of {', '.join(map(repr, choices))}, got {value!r}"
                )

    def replace(self, **changes):
        """A copy with some rules changed (checked like the original).

        Raises
        ------
        InputError
            A name that is not a rule.
        """
        unknown = sorted(set(changes) - set(RULE_NAMES))
        if unknown:
            raise InputError(f"expected label rules from {list(RULE_NAMES)}, got {unknown}")
        return dataclasses.replace(self, **changes)


#: The choices of the rules that name one.
_CHOICES = {
    "leg_candidates": ("skeleton", "som"),
    "hip_rule": ("ankle_knee", "width"),
    "arm_rule": ("proportions", "som"),
    "shoulder_rule": ("axis", "width", "som"),
}
#: The names of the rules, in field order.
RULE_NAMES = tuple(field.name for field in dataclasses.fields(LabelRules))


def as_rules(rules):
    """A :class:`LabelRules` from one, a preset name, or None (geomark's).

    >>> as_rules("thesis").hip_height
    0.515
    """
    if rules is None:
        return GEOMARK_RULES
    if isinstance(rules, LabelRules):
        return rules
    if isinstance(rules, str) and rules in PRESETS:
        return PRESETS[rules]
    raise InputError(f"expected rules as a LabelRules or one of {sorted(PRESETS)}, got {rules!r}")


def check_number(value, name, low, high, *, open_low=False, open_high=False):
    """Return ``value`` as a float if it is a real number in the range, else raise.

    The range is ``[low, high]``, open at either end when asked; the message
    names the parameter, the range and the value, on one line.

    >>> check_number(-1, "depth_radius", 0, float("inf"), open_low=True, open_high=True)
    Traceback (most recent call last):
    ...
    geomark.errors.InputError: expected depth_radius in (0, inf), got -1
    """
    number = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
    inside = number and (low < value if open_low else low <= value)
    inside = inside and (value < high if open_high else value <= high)
    if not inside:
        brackets = ("(" if open_low else "[", ")" if open_high else "]")
        raise InputError(
            f"expected {name} in {brackets[0]}{low:g}, {high:g}{brackets[1]}, got {value!r}"
        )
    return float(value)


# the presets are built last: building one runs the checks above
#: geomark's rules (the defaults of :class:`LabelRules`; module docstring).
GEOMARK_RULES = LabelRules()
#: Thesis §3.3.4 (the module's notes say how its heights are read).
THESIS_RULES = LabelRules(
    knee_height=0.285,
    hip_height=0.515,
    hip_rule="ankle_knee",
    leg_candidates="som",
    ankle_height=None,
    arm_rule="som",
    head_offset=None,
    shoulder_rule="som",
)
#: The named presets.
PRESETS = {"geomark": GEOMARK_RULES, "thesis": THESIS_RULES}
