"""ANSUR II: the real adults the synthetic population is fitted to, and the
"ANSUR protocol" for the 12 segment features of thesis Table 3.

ANSUR II (U.S. Army, 2012; 4,082 men and 1,986 women) ships inside geomark
as package data (``geomark/data/ansur2/``, gzip-compressed latin-1 CSV files:
lengths in mm, ``weightkg`` in tenths of a kilogram; provenance in the README
beside them). ``$GEOMARK_ANSUR_DIR`` or ``load_ansur(directory)`` points at
other copies of the same two tables (plain or gzipped).

The ANSUR protocol
------------------
ANSUR has no joint centres, so each of the 12 features (DESIGN.md order) is
stood for by the ANSUR measurement that spans the same segment:

=================  ==========================================================
feature            ANSUR II columns
=================  ==========================================================
shank              ``lateralfemoralepicondyleheight − lateralmalleolusheight``
thigh              ``trochanterionheight − lateralfemoralepicondyleheight``
lower_arm          ``radialestylionlength`` (radiale to radial stylion)
upper_arm          ``acromionradialelength`` (acromion to radiale)
shoulder_breadth   ``biacromialbreadth``
hip_breadth        ``bicristalbreadth`` (skeletal pelvis breadth; the hip
                   joint centres are a fixed fraction of pelvic width apart)
hip_height         ``trochanterionheight`` (the greater trochanter is level
                   with the hip joint centre)
height             ``stature``
=================  ==========================================================

ANSUR II measures bilateral dimensions on one side only, so the left and the
right feature of a pair are both that one value. With exactly equal columns
LDA is the same as on the 8 distinct features, which is what
:func:`geomark.classify.lda_accuracy` fits (no collinear-variable warning, same accuracy).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import gzip
import importlib.resources
import os
from pathlib import Path

import numpy as np

from .errors import InputError

ANSUR_ENV = "GEOMARK_ANSUR_DIR"

#: The 8 distinct feature columns of the ANSUR protocol, as functions of a table.
PROTOCOL = {
    "shank": ("lateralfemoralepicondyleheight", "-", "lateralmalleolusheight"),
    "thigh": ("trochanterionheight", "-", "lateralfemoralepicondyleheight"),
    "lower_arm": ("radialestylionlength",),
    "upper_arm": ("acromionradialelength",),
    "shoulder_breadth": ("biacromialbreadth",),
    "hip_breadth": ("bicristalbreadth",),
    "hip_height": ("trochanterionheight",),
    "height": ("stature",),
}

#: Which of the 8 distinct columns each of the 12 features of DESIGN.md is.
FEATURE_COLUMNS = (0, 0, 1, 1, 2, 2, 3, 3, 4, 5, 6, 7)

#: ANSUR measurements the population fit matches (mm; mass in kg).
FIT_MEASURES = (
    "stature",
    "lateralmalleolusheight",
    "lateralfemoralepicondyleheight",
    "trochanterionheight",
    "acromionradialelength",
    "radialestylionlength",
    "biacromialbreadth",
    "bicristalbreadth",
    "mass",
)


@dataclasses.dataclass
class Ansur:
    """The ANSUR II table.

    Attributes
    ----------
    subject_id : (n,) int
    male : (n,) bool
    age : (n,) float
        Years.
    columns : dict of str to (n,) float
        Every numeric measurement in mm, plus ``mass`` in kg.
    """

    subject_id: np.ndarray
    male: np.ndarray
    age: np.ndarray
    columns: dict

    def __len__(self):
        return len(self.subject_id)

    def measures(self, names=FIT_MEASURES):
        """(n, len(names)) float : the named columns."""
        return np.column_stack([self.columns[name] for name in names])

    def protocol_features(self, *, distinct=False):
        """The ANSUR protocol features (module docstring).

        Returns
        -------
        (n, 12) float, or (n, 8) with ``distinct=True``.
        """
        cols = []
        for spec in PROTOCOL.values():
            value = self.columns[spec[0]].copy()
            if len(spec) == 3:
                value -= self.columns[spec[2]]
            cols.append(value)
        distinct_cols = np.column_stack(cols)
        return distinct_cols if distinct else distinct_cols[:, FEATURE_COLUMNS]


def ansur_dir():
    """Directory of the ANSUR II tables: ``$GEOMARK_ANSUR_DIR`` or geomark's own copy."""
    env = os.environ.get(ANSUR_ENV)
    if env:
        return Path(env)
    return Path(str(importlib.resources.files("geomark") / "data" / "ansur2"))


@functools.lru_cache(maxsize=2)
def load_ansur(directory=None):
    """Read ANSUR II (men then women).

    Parameters
    ----------
    directory : str or Path, optional
        Default :func:`ansur_dir`.

    Returns
    -------
    Ansur

    Raises
    ------
    InputError
        When the CSV files are not there (the message says where it looked).
    """
    directory = Path(directory) if directory is not None else ansur_dir()
    rows = []
    for sex in ("MALE", "FEMALE"):
        rows.extend(_read_table(directory, f"ANSUR_II_{sex}_Public.csv"))
    numeric = [k for k, v in rows[0].items() if _is_number(v) and k not in ("SubjectId",)]
    columns = {k: np.array([float(r[k]) for r in rows]) for k in numeric}
    columns["mass"] = columns["weightkg"] / 10.0
    return Ansur(
        subject_id=np.array([int(r["SubjectId"]) for r in rows]),
        male=np.array([r["Gender"] == "Male" for r in rows]),
        age=columns["Age"],
        columns=columns,
    )


def _read_table(directory, name):
    """Rows of one ANSUR II table, from ``name`` or ``name.gz`` in ``directory``."""
    for path, opener in ((directory / name, open), (directory / f"{name}.gz", gzip.open)):
        if path.is_file():
            with opener(path, "rt", encoding="latin-1", newline="") as f:
                return list(csv.DictReader(f))
    raise InputError(
        f"expected the ANSUR II table {name} (or {name}.gz) in {directory} "
        f"(set {ANSUR_ENV}), got no such file"
    )


def _is_number(text):
    try:
        float(text)
    except ValueError:
        return False
    return True
