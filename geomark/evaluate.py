"""Marker error statistics: estimated markers against truth markers.

Errors are 3-D Euclidean distances in millimetres, per marker, summarised
beside the thesis' Table 9 (mean errors of maier2011 over 3,825 CAESAR
subjects).
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .markers import MARKER_NAMES
from .units import mm_per_unit

#: Mean marker error of maier2011 per joint, mm (thesis Table 9; where the
#: two sides differ the range is given).
THESIS_TABLE9 = {
    "head": "22",
    "shoulder": "32–33",
    "elbow": "28–29",
    "wrist": "17–21",
    "hip": "64–75",
    "knee": "38",
    "ankle": "37–40",
    "all": "36.5",
}


def marker_errors(estimated, truth):
    """3-D distance between estimated and truth markers, in millimetres.

    Parameters
    ----------
    estimated, truth : MarkerSet
        In the same frame; their units may differ.

    Returns
    -------
    (13,) float
        In :data:`~geomark.markers.MARKER_NAMES` order; ``nan`` where either
        marker is missing.
    """
    a = estimated.to_array() * mm_per_unit(estimated.units)
    b = truth.to_array() * mm_per_unit(truth.units)
    return np.linalg.norm(a - b, axis=1)


def error_table(estimated, truth):
    """Per-marker mean, median and max error over many scans.

    Parameters
    ----------
    estimated, truth : sequence of MarkerSet
        Pairs, in the same order.

    Returns
    -------
    dict
        ``"errors"``: (k, 13) float mm; ``"rows"``: one dict per marker plus
        ``"all"`` (every marker of every scan) with ``name``, ``n``,
        ``mean``, ``median``, ``max`` (mm, missing markers left out) and
        ``thesis`` (the thesis' Table 9 mean, a string).
    """
    estimated, truth = list(estimated), list(truth)
    if len(estimated) != len(truth) or not estimated:
        raise InputError(
            f"expected equally many estimated and truth marker sets, got "
            f"{len(estimated)} and {len(truth)}"
        )
    errors = np.array([marker_errors(e, t) for e, t in zip(estimated, truth)])
    rows = [_row(name, errors[:, i]) for i, name in enumerate(MARKER_NAMES)]
    rows.append(_row("all", errors.ravel()))
    return {"errors": errors, "rows": rows}


def format_error_table(table, *, title=None):
    """The rows of :func:`error_table` as a markdown table.

    Examples
    --------
    >>> print(format_error_table({"rows": [{"name": "all", "n": 1, "mean": 1.0,
    ...     "median": 1.0, "max": 1.0, "thesis": "36.5"}]}).splitlines()[-1])
    | all | 1 | 1.0 | 1.0 | 1.0 | 36.5 |
    """
    lines = [f"**{title}**", ""] if title else []
    lines += [
        "| marker | n | mean (mm) | median (mm) | max (mm) | thesis Table 9 mean (mm) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for row in table["rows"]:
        lines.append(
            f"| {row['name']} | {row['n']} | {row['mean']:.1f} | {row['median']:.1f} "
            f"| {row['max']:.1f} | {row['thesis']} |"
        )
    return "\n".join(lines)


def _row(name, errors):
    errors = errors[np.isfinite(errors)]
    joint = name.rpartition("_")[2]
    stats = (
        (float(errors.mean()), float(np.median(errors)), float(errors.max()))
        if len(errors)
        else (np.nan, np.nan, np.nan)
    )
    return dict(zip(("mean", "median", "max"), stats)) | {
        "name": name,
        "n": int(len(errors)),
        "thesis": THESIS_TABLE9[joint],
    }
