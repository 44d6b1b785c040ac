"""Anthropometric labelling of maier2011 (thesis §3.3.4), with geomark's refinements.

:func:`label_markers` turns the centres of a segmentation (the pruned SOM
nodes, by default) and the medial axis of a body's alpha hull - both in the
normalised coronal space of :mod:`geomark.project` - into the 13 markers, in
2-D, with flags, following one :class:`LabelRules`. One module a topic:

* :mod:`~geomark.label.params` - :class:`LabelRules` and its presets;
* :mod:`~geomark.label.labelling` - the stage itself, :func:`label_markers`;
* :mod:`~geomark.label.rules` - body parts, legs, hips, head;
* :mod:`~geomark.label.arms` - shoulders, elbows, wrists;
* :mod:`~geomark.label.refine` - fill-ins for parts that were not seen.
"""

from . import arms, refine, rules
from .labelling import Labelling, label_markers
from .params import GEOMARK_RULES, PRESETS, RULE_NAMES, THESIS_RULES, LabelRules, as_rules

__all__ = [
    "GEOMARK_RULES",
    "PRESETS",
    "RULE_NAMES",
    "THESIS_RULES",
    "LabelRules",
    "Labelling",
    "arms",
    "as_rules",
    "label_markers",
    "refine",
    "rules",
]
