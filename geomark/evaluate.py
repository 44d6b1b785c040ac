"""Marker error statistics: estimated markers against truth markers.

Errors are 3-D Euclidean distances in millimetres, per marker, summarised
beside the thesis' Table 9 (maier2011 over 3,825 CAESAR subjects): mean,
minimum, maximum, median and variance, per marker and per group (a site, a
gender). Beside the distance: the error in the coronal plane (what the
thesis' 2-D method sees), the signed bias along the body's own axes (left,
back, up: a systematic error is the first thing to look for), and how well
the flags catch the gross errors.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .markers import MARKER_NAMES
from .units import mm_per_unit

#: The 13 markers' rows of thesis Table 9 and its "All Distances" row: mean,
#: minimum, maximum, median (mm) and variance (mm²) of the distance of
#: maier2011's markers to truth on CAESAR.
THESIS_TABLE9_ROWS = {
    "head": (21.73, 3.49, 39.60, 21.37, 65.33),
    "left_shoulder": (32.27, 15.35, 51.38, 31.36, 54.82),
    "right_shoulder": (32.99, 16.11, 76.10, 32.08, 120.76),
    "left_elbow": (29.17, 12.79, 66.29, 26.71, 136.39),
    "right_elbow": (28.46, 12.73, 53.72, 26.42, 70.64),
    "left_wrist": (16.65, 2.91, 37.73, 14.21, 91.28),
    "right_wrist": (20.59, 10.74, 37.68, 18.78, 44.38),
    "left_hip": (63.72, 10.11, 128.80, 57.56, 544.97),
    "right_hip": (75.09, 42.67, 134.31, 69.47, 443.65),
    "left_knee": (38.34, 1.83, 65.82, 43.53, 281.34),
    "right_knee": (38.45, 0.64, 66.92, 44.35, 290.40),
    "left_ankle": (39.51, 9.70, 73.05, 36.20, 197.66),
    "right_ankle": (37.40, 15.75, 68.82, 33.52, 202.91),
    "all": (36.49, 0.64, 134.31, 31.66, 444.99),
}

#: Error classes of :func:`flag_summary`, mm: a flag should be on every gross
#: error and on few good markers.
GROSS_ERROR_MM = 50.0
FAR_ERROR_MM = 100.0
GOOD_ERROR_MM = 25.0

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


def marker_offsets(estimated, truth):
    """Signed error of each marker along the body's axes, in millimetres.

    ``estimated`` and ``truth`` are as for :func:`marker_errors`. Returns a
    (13, 3) float array: ``estimated − truth`` along the CAESAR axes — x the
    subject's left, y the back, z up — of the estimate's frame (its
    ``frame["rotation"]`` maps the input's axes to them; without one the
    input is taken to be in the CAESAR frame already); ``nan`` where either
    marker is missing.

    Examples
    --------
    >>> import numpy as np
    >>> from geomark.markers import MarkerSet
    >>> truth = MarkerSet.from_array(np.zeros((13, 3)))
    >>> # a scan whose x axis points to the subject's back: +5 mm along it
    >>> turned = {"rotation": [[0, 1, 0], [1, 0, 0], [0, 0, 1]]}
    >>> est = MarkerSet.from_array(np.tile([5.0, 0, 0], (13, 1)), frame=turned)
    >>> marker_offsets(est, truth)[0].tolist()
    [0.0, 5.0, 0.0]
    """
    offsets = estimated.to_array() * mm_per_unit(estimated.units)
    offsets = offsets - truth.to_array() * mm_per_unit(truth.units)
    rotation = estimated.frame.get("rotation")
    if rotation is None:
        return offsets
    rotation = np.asarray(rotation, dtype=np.float64)
    if rotation.shape != (3, 3):
        raise InputError(f"expected a 3 × 3 frame rotation, got shape {rotation.shape}")
    return offsets @ rotation.T


def error_table(estimated, truth, *, groups=None):
    """Per-marker error statistics over many scans: thesis Table 9 and more.

    Parameters
    ----------
    estimated, truth : sequence of MarkerSet
        Pairs, in the same order.
    groups : sequence of str, optional
        A group per pair (a site, a gender); every group then gets its own
        rows beside those of ``"all"``.

    Returns
    -------
    dict
        ``"errors"``: (k, 13) float, 3-D distances, mm; ``"offsets"``:
        (k, 13, 3) float, signed errors along left, back, up
        (:func:`marker_offsets`); ``"rows"``: per group (``"all"`` first),
        one dict per marker and one named ``"all"`` (every marker of every
        scan), with ``name``, ``group``, ``n``, ``mean``, ``min``, ``max``,
        ``median``, ``variance`` (mm², ddof 1) of the 3-D distance,
        ``coronal_mean`` and ``coronal_median`` (the distance in the coronal
        plane, left and up only), ``bias`` (mean signed error, left/back/up,
        mm) and ``thesis`` (the thesis' Table 9 mean, a string). Missing
        markers are left out.
    """
    estimated, truth = list(estimated), list(truth)
    if len(estimated) != len(truth) or not estimated:
        raise InputError(
            f"expected equally many estimated and truth marker sets, got "
            f"{len(estimated)} and {len(truth)}"
        )
    offsets = np.array([marker_offsets(e, t) for e, t in zip(estimated, truth)])
    errors = np.linalg.norm(offsets, axis=2)
    coronal = np.linalg.norm(offsets[:, :, [0, 2]], axis=2)
    labels = np.full(len(estimated), "all", dtype=object)
    names = ["all"]
    if groups is not None:
        groups = np.asarray([str(g) for g in groups], dtype=object)
        if groups.shape != labels.shape:
            raise InputError(f"expected one group per pair ({len(labels)}), got {len(groups)}")
        names += sorted(set(groups))
    rows = []
    for group in names:
        keep = np.ones(len(labels), dtype=bool) if group == "all" else groups == group
        picked = (errors[keep], coronal[keep], offsets[keep])
        for i, name in enumerate(MARKER_NAMES):
            rows.append(_row(name, group, *(a[:, i] for a in picked)))
        rows.append(_row("all", group, *(a.reshape(-1, *a.shape[2:]) for a in picked)))
    return {"errors": errors, "offsets": offsets, "rows": rows}


def flag_summary(estimated, errors):
    """How well the markers' flags catch their gross errors.

    Parameters
    ----------
    estimated : sequence of MarkerSet
    errors : (k, 13) float
        Their errors, mm (e.g. ``error_table(...)["errors"]``).

    Returns
    -------
    dict
        ``gross`` (markers more than :data:`GROSS_ERROR_MM` off),
        ``gross_flagged`` (the share of them with any flag), ``far`` and
        ``far_unflagged`` (more than :data:`FAR_ERROR_MM` off, and how many
        of those carry no flag), ``good`` and ``good_flagged`` (within
        :data:`GOOD_ERROR_MM`, and the share of those flagged: false alarms).

    Examples
    --------
    >>> import numpy as np
    >>> from geomark.markers import MarkerSet
    >>> ms = MarkerSet.from_array(np.zeros((13, 3)), flags={"head": ["inferred"]})
    >>> errors = np.array([[120.0] + [10.0] * 12])
    >>> s = flag_summary([ms], errors)
    >>> s["gross"], s["gross_flagged"], s["far_unflagged"], s["good_flagged"]
    (1, 1.0, 0, 0.0)
    """
    estimated = list(estimated)
    errors = np.asarray(errors, dtype=np.float64)
    if errors.shape != (len(estimated), len(MARKER_NAMES)):
        raise InputError(
            f"expected ({len(estimated)}, {len(MARKER_NAMES)}) errors, got {errors.shape}"
        )
    flagged = np.array([[bool(ms.flags[name]) for name in MARKER_NAMES] for ms in estimated])
    flagged = flagged.reshape(errors.shape)
    gross, far = errors > GROSS_ERROR_MM, errors > FAR_ERROR_MM
    good = errors < GOOD_ERROR_MM

    def share(mask):
        return float(flagged[mask].mean()) if mask.any() else float("nan")

    return {
        "gross": int(gross.sum()),
        "gross_flagged": share(gross),
        "far": int(far.sum()),
        "far_unflagged": int((far & ~flagged).sum()),
        "good": int(good.sum()),
        "good_flagged": share(good),
    }


def format_error_table(table, *, title=None, group="all"):
    """The rows of one group of :func:`error_table` as a markdown table.

    Examples
    --------
    >>> row = {"name": "all", "group": "all", "n": 1, "mean": 1.0, "min": 1.0, "max": 1.0,
    ...        "median": 1.0, "variance": 0.0, "coronal_mean": 1.0, "bias": [1.0, 0.0, 0.0],
    ...        "thesis": "36.5"}
    >>> print(format_error_table({"rows": [row]}).splitlines()[-1])
    | all | 1 | 1.0 | 1.0 | 1.0 | 1.0 | 0 | 1.0 | +1 / +0 / +0 | 36.5 |
    """
    lines = [f"**{title}**", ""] if title else []
    lines += [
        "| marker | n | mean (mm) | min | max | median | variance (mm²) | coronal mean "
        "| bias left / back / up | thesis Table 9 mean |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in table["rows"]:
        if row.get("group", "all") != group:
            continue
        bias = " / ".join(f"{v:+.0f}" for v in row["bias"])
        lines.append(
            f"| {row['name']} | {row['n']} | {row['mean']:.1f} | {row['min']:.1f} "
            f"| {row['max']:.1f} | {row['median']:.1f} | {row['variance']:.0f} "
            f"| {row['coronal_mean']:.1f} | {bias} | {row['thesis']} |"
        )
    return "\n".join(lines)


def _row(name, group, errors, coronal, offsets):
    present = np.isfinite(errors)
    errors, coronal, offsets = errors[present], coronal[present], offsets[present]
    joint = name.rpartition("_")[2]
    row = {"name": name, "group": group, "n": int(len(errors)), "thesis": THESIS_TABLE9[joint]}
    if not len(errors):
        nan = float("nan")
        keys = ("mean", "min", "max", "median", "variance", "coronal_mean", "coronal_median")
        return row | dict.fromkeys(keys, nan) | {"bias": [nan, nan, nan]}
    return row | {
        "mean": float(errors.mean()),
        "min": float(errors.min()),
        "max": float(errors.max()),
        "median": float(np.median(errors)),
        "variance": float(errors.var(ddof=1)) if len(errors) > 1 else 0.0,
        "coronal_mean": float(coronal.mean()),
        "coronal_median": float(np.median(coronal)),
        "bias": offsets.mean(axis=0).tolist(),
    }
