"""Units of length, the range of plausible statures, and site platform offsets.

geomark works in millimetres inside; a scan in metres or centimetres is
recognised by the size of the body it holds (:func:`geomark.preprocess.detect_units`)
or declared by the caller. This module is the one place that knows the unit
names and what they are worth.
"""

from __future__ import annotations

from .errors import InputError

#: Millimetres per unit.
UNIT_SCALE = {"mm": 1.0, "cm": 10.0, "m": 1000.0}

#: Plausible statures of a standing adult, mm; used to detect units and reject
#: clouds that cannot be a person.
STATURE_RANGE_MM = (800.0, 2500.0)

#: Height of the standing surface below the scanner origin per CAESAR site, mm.
#: The thesis' Table 8 gives ≈ 992–1000 mm; the per-site split here is ASSUMED
#: (not read from the table) and must be checked against the thesis before it
#: is relied on for real CAESAR files. geomark.synth uses the same values, so
#: synthetic scans and this option agree.
SITE_PLATFORM_OFFSETS = {"north_america": 992.0, "italy": 1000.0, "netherlands": 996.0}


def check_units(units, *, allow_none=False):
    """Return ``units`` if it names a unit of :data:`UNIT_SCALE`, else raise.

    Parameters
    ----------
    units : str or None
    allow_none : bool
        Accept ``None`` (units still to be detected).

    Raises
    ------
    InputError
        Anything but "mm", "cm", "m" (or None when allowed).

    Examples
    --------
    >>> check_units("m")
    'm'
    """
    if units is None and allow_none:
        return None
    if not isinstance(units, str) or units not in UNIT_SCALE:
        raise InputError(f"expected units 'mm', 'cm' or 'm', got {units!r}")
    return units


def mm_per_unit(units):
    """Millimetres per ``units`` (checked).

    >>> mm_per_unit("cm")
    10.0
    """
    return UNIT_SCALE[check_units(units)]
