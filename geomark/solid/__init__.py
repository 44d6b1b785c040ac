"""The 3-D method's geometry: the body taken apart in horizontal sections.

:mod:`~geomark.solid.sections` cuts and splits slabs, :mod:`~geomark.solid.parts`
follows legs, arms, trunk and head through them, :mod:`~geomark.solid.joints`
places the 13 markers on those parts. :class:`geomark.estimate.Geomark`
composes them (``method="geomark"``).
"""

from .joints import joint_markers
from .parts import Parts, centre_line, find_parts

__all__ = ["Parts", "centre_line", "find_parts", "joint_markers"]
