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


def evaluate_markers(estimated, truth, *, sites=None, genders=None):
    """Thesis Table 9 over many scans, per site and per gender, with the flags' summary.

    Parameters
    ----------
    estimated, truth : sequence of MarkerSet
        Pairs, as for :func:`error_table`.
    sites, genders : sequence of str, optional
        One label per pair; each gets its own rows.

    Returns
    -------
    dict
        ``errors`` and ``offsets`` (as :func:`error_table`), ``rows``
        (those of ``"all"``, then of every site, then of every gender) and
        ``flags`` (:func:`flag_summary`).
    """
    estimated, truth = list(estimated), list(truth)
    table = error_table(estimated, truth, groups=sites)
    rows = table["rows"]
    if genders is not None:
        by_gender = error_table(estimated, truth, groups=genders)
        rows = rows + [row for row in by_gender["rows"] if row["group"] != "all"]
    return {
        "errors": table["errors"],
        "offsets": table["offsets"],
        "rows": rows,
        "flags": flag_summary(estimated, table["errors"]),
    }


def evaluate_files(estimates, truth):
    """Marker files against their truth: what ``geomark evaluate`` prints.

    Parameters
    ----------
    estimates : sequence of str or Path
        Marker JSON (or CSV) files as ``geomark estimate --out`` and
        ``geomark batch`` write them. Each is matched to its truth by its
        file's stem, or else by the stem of the scan it names.
    truth : str or Path
        A folder of truth files named by stem (CAESAR ``.lnd``, or
        geomark.synth subject ``.json`` with gender and site), or an index
        CSV (``scan, gender[, site]``, see
        :func:`geomark.experiment.find_subjects`) whose rows' truth files lie
        beside the scans they name.

    Returns
    -------
    dict
        :func:`evaluate_markers`' result, plus ``scans`` (the stems, in
        order).

    Raises
    ------
    InputError
        An unreadable marker file, a scan evaluated twice, no truth for a
        scan, or a truth that is neither a folder nor a CSV.
    """
    from pathlib import Path

    from .experiment import read_index, subject_truth
    from .io import read_markers

    truth = Path(truth)
    if truth.is_dir():
        index = None
    elif truth.suffix.lower() == ".csv" and truth.is_file():
        index = read_index(truth)
    else:
        raise InputError(
            f"expected --truth as a folder of truth files or an index CSV, got {truth}"
        )
    estimates = list(estimates)
    if not estimates:
        raise InputError("expected at least one marker file to evaluate, got none")
    pairs, seen = [], {}
    for path in estimates:
        markers = read_markers(path)
        stems = [Path(path).stem] + ([Path(markers.scan).stem] if markers.scan else [])
        found = None
        for stem in stems:
            info = index.get(stem) if index is not None else {}
            if info is not None:
                found = subject_truth(info.get("base", truth / stem), info)
            if found is not None:
                break
        if found is None:
            where = f"the index {truth}" if index is not None else f"{truth}/"
            raise InputError(
                f"expected a truth file ({' or '.join(s + '.lnd/.json' for s in stems)}) in "
                f"{where} for {path}, got none"
            )
        if stem in seen:
            raise InputError(f"expected one marker file per scan, got {seen[stem]} and {path}")
        seen[stem] = path
        pairs.append((stem, markers, found))
    sites = [site or "unknown" for *_, (_, _, site, _) in pairs]
    genders = [
        "male" if male else "female" if male is not None else "unknown"
        for *_, (_, male, _, _) in pairs
    ]
    result = evaluate_markers(
        [markers for _, markers, _ in pairs],
        [found[0] for *_, found in pairs],
        sites=sites if set(sites) != {"unknown"} else None,
        genders=genders if set(genders) != {"unknown"} else None,
    )
    return result | {"scans": [stem for stem, *_ in pairs]}


#: Columns of :func:`write_evaluation`'s CSV: a row's keys, then its bias split per axis.
EVALUATION_COLUMNS = (
    "group", "name", "n", "mean", "min", "max", "median", "variance", "coronal_mean",
    "coronal_median", "bias_left", "bias_back", "bias_up", "thesis",
)  # fmt: skip


def format_evaluation(result):
    """:func:`evaluate_files`' result as plain text: one table per group, then the flags."""
    lines = [f"{len(result['scans'])} scans; errors in mm (variance mm²)"]
    head = (
        f"{'marker':<15}{'n':>5}{'mean':>8}{'min':>8}{'max':>8}{'median':>8}{'var':>8}"
        f"{'coronal':>9}   {'bias left / back / up':<22}{'thesis':>8}"
    )
    group = None
    for row in result["rows"]:
        if row["group"] != group:
            group = row["group"]
            lines += ["", f"[{group}]", head]
        bias = " / ".join(f"{v:+.1f}" for v in row["bias"])
        lines.append(
            f"{row['name']:<15}{row['n']:>5}{row['mean']:>8.1f}{row['min']:>8.1f}"
            f"{row['max']:>8.1f}{row['median']:>8.1f}{row['variance']:>8.0f}"
            f"{row['coronal_mean']:>9.1f}   {bias:<22}{row['thesis']:>8}"
        )
    flags = result["flags"]
    lines += [
        "",
        f"flags: {flags['gross']} markers > {GROSS_ERROR_MM:g} mm off, "
        f"{_share(flags['gross_flagged'])} of them flagged; {flags['far']} > "
        f"{FAR_ERROR_MM:g} mm, {flags['far_unflagged']} of them unflagged; {flags['good']} < "
        f"{GOOD_ERROR_MM:g} mm, {_share(flags['good_flagged'])} of them flagged",
    ]
    return "\n".join(lines)


def write_evaluation(result, path):
    """Write :func:`evaluate_files`' result as CSV, markdown or JSON, by suffix.

    CSV: one row per group and marker (:data:`EVALUATION_COLUMNS`); markdown:
    :func:`format_error_table` per group and the flags; JSON: the rows,
    flags and scans. Written whole or not at all.
    """
    import csv
    import io
    import json
    from pathlib import Path

    from .io import _write_atomic
    from .markers import to_jsonable

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".json":
        keep = ("scans", "rows", "flags")
        text = json.dumps(to_jsonable({k: result[k] for k in keep}), indent=1)
    elif suffix == ".md":
        groups = dict.fromkeys(row["group"] for row in result["rows"])
        text = "\n\n".join(
            format_error_table(result, title=f"{group}: error to truth", group=group)
            for group in groups
        )
        text += "\n\n" + format_evaluation(result).splitlines()[-1] + "\n"
    else:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(EVALUATION_COLUMNS)
        for row in result["rows"]:
            values = row | dict(zip(("bias_left", "bias_back", "bias_up"), row["bias"]))
            writer.writerow(
                [
                    f"{v:.3f}" if isinstance(v, float) else v
                    for v in map(values.get, EVALUATION_COLUMNS)
                ]
            )
        text = buffer.getvalue()
    return _write_atomic(path, lambda f: f.write(text.encode("utf-8")), what="evaluation table")


def _share(value):
    return "-" if not np.isfinite(value) else f"{100 * value:.0f} %"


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
