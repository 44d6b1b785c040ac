"""Per-marker uncertainty: a calibrated 68 % radius for every estimated marker.

The radius of a marker is a quantile of its method's 3-D error, read from a
calibration table (:func:`fit_table`; the shipped one is
``geomark/data/uncertainty.json``, fitted by
``benchmarks/calibrate_uncertainty.py`` on a tuning population and checked on
another). The table holds, per method and marker, the quantiles of the error
as a share of stature - so a radius scales with the body - for the groups of
markers that the evidence of one estimate splits them into:

``flags``
    ``"flagged"`` when the marker carries any flag (inferred, outside the
    hull, depth fallback, implausible), else ``"unflagged"``.
``view``
    ``"all-round"`` when the scan saw the trunk's back as well as its front
    (:func:`geomark.solid.parts.trunk_view`), else ``"single-view"``: one
    depth camera's view, whose depths between front and back are guesses.
    One value for every marker of a scan; known only when the scan's points
    are given.
``enclosure``
    ``"enclosed"`` when the scan's surface surrounds the marker in its
    horizontal section (points in at least :data:`ENCLOSED_SECTORS` of
    :data:`SECTORS` equal sectors around it, within :data:`ENCLOSURE_REACH`
    statures and :data:`ENCLOSURE_BAND` statures of its height), else
    ``"open"``: a marker outside the body, or on a body seen from one side
    (a single-view scan), whose depth between front and back is a guess.
    Known only when the scan's points are given.

A marker's radius is that of the most specific group its evidence names
that had at least ``min_count`` tuning markers (a term is dropped, the last
first, until one had), so it is never a guess from a handful of markers; a
method the table does not know gets no radius at all.

Within its group a radius grows with how unusual the estimate's pose is
where the marker lies (:func:`atypicality`): the Mahalanobis distance ``d``
of its chain - the arm's shoulder-elbow and elbow-wrist vectors, the
leg's hip-knee and knee-ankle, the head against the shoulders - from the
tuning estimates' chains. The table holds, per joint, the slope ``b`` of
a line through the tuning errors against ``d`` over its value at
``d = 0`` (:func:`_fit_widening`): the group's quantiles are those of the
errors divided by ``1 + b d``, and a radius is multiplied by it (a
normalised split-conformal radius: still
calibrated on the tuning population, and wider on a pose it saw little
of - an arm raised higher or bent further than most). Each method's entry
names the terms it was fitted with, so an entry fitted before a term was
added keeps its groups. Left and right
markers share their joint's group (the errors are pooled over both sides).
Each radius is a split-conformal quantile of the group's tuning errors, so a
new marker of the same population falls within it with probability at least
the level. docs/uncertainty.md has the calibration.

The radius means: the true marker lies within this 3-D distance of the
estimate with probability about 0.68 - it is a radius in 3-D, not a
per-axis sigma (for an isotropic Gaussian error of per-axis sigma s it would
be ``s * sqrt(chi2.ppf(0.68, 3)) = 1.87 s``).
"""

from __future__ import annotations

import dataclasses
import functools
import importlib.resources
import itertools
import json
from pathlib import Path

import numpy as np
from scipy.stats import theilslopes

from ._validation import check_points
from .errors import InputError
from .evaluate import marker_errors
from .markers import MARKER_NAMES, MarkerSet, _height_bands
from .plausibility import to_caesar
from .preprocess import PreparedScan
from .solid.parts import trunk_view
from .units import mm_per_unit

#: The evidence terms, most general first (the last is dropped first).
TERMS = ("flags", "view", "enclosure")
#: Quantile levels a table holds radii for; 0.68 is the MarkerSet's.
LEVELS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.68, 0.7, 0.8, 0.9, 0.95)
#: The level of :attr:`MarkerSet.uncertainty`.
LEVEL = 0.68
#: Fewest tuning markers a group's quantiles are fitted from.
MIN_COUNT = 10
#: Sectors of the horizontal section around a marker, and how many must
#: hold points for it to be enclosed (chosen on the tune population: 14 of
#: 16 separated the errors better than 12 of 16).
SECTORS = 16
ENCLOSED_SECTORS = 14
#: Horizontal reach and half-height of the section, shares of stature.
ENCLOSURE_REACH = 0.08
ENCLOSURE_BAND = 0.01
#: The chains whose pose widens their markers' radii (:func:`atypicality`):
#: per chain, its joints, whose markers it widens.
CHAINS = {"arm": ("shoulder", "elbow", "wrist"), "leg": ("hip", "knee", "ankle"), "head": ("head",)}
#: Fewest tuning chains a chain's mean and covariance are fitted from.
MIN_CHAINS = 30
#: Each marker's joint (``"left_elbow"`` -> ``"elbow"``), in MARKER_NAMES' order.
_JOINTS = tuple(name.rpartition("_")[2] for name in MARKER_NAMES)


def with_uncertainty(markers, *, method=None, table=None, points=None):
    """The markers with their 68 % radii filled in (:attr:`MarkerSet.uncertainty`).

    Parameters
    ----------
    markers : MarkerSet
        An estimate whose frame holds its ``stature`` (every estimate's does);
        without one, or for a method the table does not know, the
        uncertainty is left empty.
    method : str, optional
        The method whose calibration to read; the markers' ``method`` by default.
    table : dict or str or os.PathLike, optional
        A table from :func:`fit_table` or its JSON file; the shipped one by default.
    points : (n, 3) float or geomark.io.Scan or geomark.preprocess.PreparedScan, optional
        The scan's points, in the markers' frame and units, or the prepared
        scan of the estimate (its body points, taken back to that frame; what
        the calibration read): adds the ``view`` and ``enclosure`` evidence
        (its radii are sharper; without points the radii are those of the
        flags alone, calibrated over all scans).

    Returns
    -------
    MarkerSet
        A new marker set (the same markers, flags and frame); radii in its units.

    Examples
    --------
    >>> import numpy as np
    >>> from geomark.markers import MarkerSet
    >>> group = {"count": 20, "radius": [0.01] * len(LEVELS)}
    >>> table = {"levels": list(LEVELS), "methods": {"demo": {"scale": "stature",
    ...          "markers": {name: {"all": group} for name in MARKER_NAMES}}}}
    >>> ms = MarkerSet.from_array(np.zeros((13, 3)), method="demo", frame={"stature": 1800.0})
    >>> with_uncertainty(ms, table=table).uncertainty["head"]
    18.0
    >>> with_uncertainty(ms, method="other", table=table).uncertainty
    {}
    """
    radii = marker_radii(markers, method=method, table=table, points=points)
    return dataclasses.replace(markers, uncertainty=radii)


def marker_radii(
    markers, *, method=None, table=None, points=None, level=LEVEL, terms=TERMS, evidence=None
):
    """Each marker's radius at one quantile ``level``, in the markers' units: its
    group's, widened by its chain's :func:`atypicality` where the table's
    entry holds a model of it (and the markers' frame says how to reach the
    CAESAR frame).

    Parameters are those of :func:`with_uncertainty`, and:

    level : float
        One of the table's ``levels``: the share of true markers meant to
        lie within the radius.
    terms : sequence of str
        The evidence terms to use (of :data:`TERMS`); fewer terms give the
        coarser, still calibrated, radii (for comparing what each term adds).
    evidence : dict, optional
        The markers' :func:`marker_evidence` when already at hand (``points``
        is then not read).

    Returns
    -------
    dict of str to float
        Only the markers given (not ``nan``) whose method, stature and
        group are known.
    """
    if not isinstance(markers, MarkerSet):
        raise InputError(f"expected a MarkerSet, got {type(markers).__name__}")
    table = load_table(table)
    method = markers.method if method is None else method
    entry = table["methods"].get(method)
    stature = _stature_mm(markers) / mm_per_unit(markers.units)
    if entry is None or not stature > 0:
        return {}
    if level not in table["levels"]:
        raise InputError(f"expected level one of {table['levels']}, got {level!r}")
    column = table["levels"].index(level)
    unknown = sorted(set(terms) - set(TERMS), key=str)
    if unknown:
        raise InputError(f"expected terms from {TERMS}, got {unknown}")
    # stature is in the markers' units; a radius fitted in mm is converted to them
    scale = stature if entry["scale"] == "stature" else 1.0 / mm_per_unit(markers.units)
    if evidence is None:
        evidence = marker_evidence(markers, points)
    # the entry's own terms, in its order (an older entry knows fewer of them)
    terms = [term for term in entry.get("terms", table.get("terms", TERMS)) if term in terms]
    widening = _widening(markers, entry.get("atypicality"))
    radii = {}
    for name, wider in zip(MARKER_NAMES, widening):
        groups = entry["markers"].get(name, {})
        keys = [key for key in group_keys(evidence[name], terms) if key in groups]
        if keys and np.isfinite(markers[name]).all():
            radii[name] = scale * wider * groups[keys[0]]["radius"][column]
    return radii


def atypicality(markers, chains):
    """(13,) float : each marker's chain's Mahalanobis distance from the tuning chains.

    Parameters
    ----------
    markers : MarkerSet
        An estimate whose frame holds its stature and how to take it to the
        CAESAR frame (every estimate's does).
    chains : dict
        Per chain of :data:`CHAINS`, ``{"mean": (6,), "precision": (6, 6)}``
        of the tuning estimates' :func:`chain_vectors` (a table entry's
        ``atypicality["chains"]``).

    Returns
    -------
    (13,) float
        ``nan`` for a marker whose chain has a marker missing, or a chain
        the table has no model of.
    """
    return _distances(chain_vectors(markers), chains)


def _distances(vectors, chains):
    """(13,) float : :func:`atypicality` from an estimate's :func:`chain_vectors`."""
    out = np.full(len(MARKER_NAMES), np.nan)
    for (chain, names), vector in vectors.items():
        model = chains.get(chain)
        if model is None or not np.isfinite(vector).all():
            continue
        offset = vector - np.asarray(model["mean"])
        distance = float(np.sqrt(max(offset @ np.asarray(model["precision"]) @ offset, 0.0)))
        for name in names:
            out[MARKER_NAMES.index(name)] = distance
    return out


def chain_vectors(markers):
    """Each chain's pose: ``{(chain, its marker names): (6,) float}``, shares of stature.

    An arm: its elbow less its shoulder, its wrist less its elbow; a leg:
    knee less hip, ankle less knee (the right side's mirrored across, so both
    sides share one model); the head: the head less the shoulders' middle,
    and the left shoulder less the right. In the CAESAR frame, so the
    vectors do not depend on the scan's own axes or units.
    """
    caesar = to_caesar(markers) / _stature_mm(markers)
    at = dict(zip(MARKER_NAMES, caesar))
    out = {}
    for chain, joints in CHAINS.items():
        if chain == "head":
            middle = (at["left_shoulder"] + at["right_shoulder"]) / 2
            vector = np.r_[at["head"] - middle, at["left_shoulder"] - at["right_shoulder"]]
            out[chain, ("head",)] = vector
            continue
        for side, mirror in (("left", 1.0), ("right", -1.0)):
            names = tuple(f"{side}_{joint}" for joint in joints)
            top, middle, end = (at[name] * [mirror, 1.0, 1.0] for name in names)
            out[chain, names] = np.r_[middle - top, end - middle]
    return out


def _widening(markers, model):
    """(13,) float : ``1 + b d`` per marker (1 without a model, a frame to read, or a d)."""
    ones = np.ones(len(MARKER_NAMES))
    if not model:
        return ones
    try:
        distance = atypicality(markers, model["chains"])
    except InputError:  # a frame that does not say how to reach the CAESAR frame
        return ones
    return _widened(distance, model["slopes"])


def _widened(distance, slopes):
    """``1 + b d`` for markers' (..., 13) distances, 1 where a distance is nan."""
    b = np.array([slopes.get(joint, 0.0) for joint in _JOINTS])
    return np.where(np.isfinite(distance), 1.0 + b * np.nan_to_num(distance), 1.0)


def marker_evidence(markers, points=None):
    """What one estimate says about each marker's error (the groups of :data:`TERMS`).

    Parameters
    ----------
    markers : MarkerSet
    points : (n, 3) float or geomark.io.Scan or geomark.preprocess.PreparedScan, optional
        The scan's points in the markers' frame and units, or the estimate's
        prepared scan; the ``view`` and ``enclosure`` terms need them and the
        markers' frame (rotation, origin, scale_to_mm).

    Returns
    -------
    dict of str to dict of str to str
        Per marker name, per term, its group (``{"flags": "flagged", ...}``).
    """
    evidence = {
        name: {"flags": "flagged" if markers.flags[name] else "unflagged"} for name in MARKER_NAMES
    }
    if points is None:
        return evidence
    if isinstance(points, PreparedScan):
        points = points.frame.to_input(points.points)
    points = check_points(getattr(points, "points", points), name="scan points")
    stature = _stature_mm(markers)
    if not stature > 0:
        raise InputError(
            f"expected the markers' frame to hold a stature, got {markers.frame.get('stature')!r}"
        )
    caesar = to_caesar(markers)  # raises when the frame does not say how
    frame = markers.frame
    rotation = np.asarray(frame["rotation"], dtype=np.float64)
    body = float(frame["scale_to_mm"]) * (points - np.asarray(frame["origin"])) @ rotation.T
    view = "all-round" if trunk_view(body, stature)[1] else "single-view"
    enclosed = _enclosed(caesar, body, stature)
    for name, inside in zip(MARKER_NAMES, enclosed):
        evidence[name]["view"] = view
        evidence[name]["enclosure"] = "enclosed" if inside else "open"
    return evidence


def group_keys(evidence, terms=TERMS):
    """The table keys of a marker's groups, most specific first, ending with ``"all"``.

    The key joins the marker's evidence in the order of ``terms`` (a table
    entry's own), leaving out the terms the evidence does not hold.

    >>> evidence = {"flags": "flagged", "view": "all-round", "enclosure": "open"}
    >>> group_keys(evidence)
    ['flagged/all-round/open', 'flagged/all-round', 'flagged', 'all']
    >>> group_keys(evidence, terms=("flags", "enclosure"))
    ['flagged/open', 'flagged', 'all']
    >>> group_keys({"flags": "unflagged"})
    ['unflagged', 'all']
    """
    values = [evidence[term] for term in terms if term in evidence]
    return ["/".join(values[:n]) for n in range(len(values), 0, -1)] + ["all"]


def fit_table(
    samples, *, levels=LEVELS, min_count=MIN_COUNT, by_stature=True, widen=True, source=""
):
    """A calibration table: per method, marker and evidence group, the error quantiles.

    Parameters
    ----------
    samples : dict of str to sequence of (MarkerSet, MarkerSet, dict)
        Per method, its tuning estimates: (estimate, truth, the estimate's
        :func:`marker_evidence`). Each estimate's frame holds its stature.
    levels : sequence of float
        Quantile levels, in (0, 1).
    min_count : int
        A group with fewer markers (both sides of a joint together) is left
        out, so its markers fall back to a coarser group.
    by_stature : bool
        Fit the errors as shares of each estimate's stature (radii then grow
        with the body) rather than in mm.
    widen : bool
        Fit how the errors grow with the :func:`atypicality` of the markers'
        chains, and the quantiles of the errors divided by it (the entry's
        ``atypicality``); left out when an estimate's frame cannot be taken
        to the CAESAR frame, or a chain has fewer than :data:`MIN_CHAINS`.
    source : str
        What the table was fitted on, kept in it.

    Returns
    -------
    dict
        JSON-ready: ``{"levels", "min_count", "terms", "methods": {method:
        {"source", "scans", "scale", "terms", "markers": {name: {group:
        {"count", "radius"}}}, "atypicality": {"chains": {chain: {"mean",
        "precision"}}, "slopes": {joint: b}}}}}``; a radius is a share of
        stature (``scale`` ``"stature"``) or mm (``"mm"``), one per level; a
        group's key joins its evidence in the order of ``terms``
        (:func:`group_keys`).
    """
    levels = [float(q) for q in levels]
    if not levels or not all(0 < q < 1 for q in levels):
        raise InputError(f"expected quantile levels in (0, 1), got {levels}")
    methods = {}
    for method, rows in samples.items():
        rows = list(rows)
        all_errors = []
        for estimate, truth, _ in rows:
            errors = marker_errors(estimate, truth)
            if by_stature:
                stature = _stature_mm(estimate)
                if not stature > 0:
                    raise InputError(
                        f"expected every estimate's frame to hold a stature, got "
                        f"{estimate.frame.get('stature')!r} in {estimate.scan or 'a scan'}"
                    )
                errors = errors / stature
            all_errors.append(errors)
        all_errors = np.array(all_errors).reshape(len(rows), len(MARKER_NAMES))
        model, widening = None, np.ones_like(all_errors)
        if widen:
            model, widening = _fit_widening([row[0] for row in rows], all_errors)
        groups = {}  # (joint, key) -> errors
        for (_, _, evidence), errors in zip(rows, all_errors / widening):
            for name, joint, error in zip(MARKER_NAMES, _JOINTS, errors):
                if not np.isfinite(error):
                    continue
                for terms in _subsets(TERMS):
                    if all(term in evidence[name] for term in terms):
                        key = group_keys(evidence[name], terms)[0]
                        groups.setdefault((joint, key), []).append(error)
        markers = {}
        for name, joint in zip(MARKER_NAMES, _JOINTS):
            markers[name] = {
                key: {"count": len(errors), "radius": _quantiles(errors, levels)}
                for (j, key), errors in sorted(groups.items())
                if j == joint and len(errors) >= min_count
            }
        methods[method] = {
            "source": source,
            "scans": len(rows),
            "scale": "stature" if by_stature else "mm",
            "terms": list(TERMS),
            "markers": markers,
        }
        if model:
            methods[method]["atypicality"] = model
    return {"levels": levels, "min_count": int(min_count), "terms": list(TERMS), "methods": methods}


def _fit_widening(estimates, errors):
    """The entry's ``atypicality``: per chain the tuning chains' mean and precision,
    per joint the slope ``b`` of its errors against ``d`` over the line's
    value at ``d = 0``, 0 where the errors do not grow with ``d`` (an unusual
    pose only widens a radius). The line is Theil-Sen's, the median of the
    pairwise slopes, so the few markers a degradation puts 100 mm off do not
    set it (on tune, fitted on the half of its subjects with the more usual
    poses, the other half's coverage: least squares 0.617, least squares on
    the unflagged markers 0.628, Theil-Sen 0.633, none 0.552).

    Returns the model and the estimates' (n, 13) ``1 + b d``; None and ones
    when an estimate's frame cannot be taken to the CAESAR frame or a chain
    has too few estimates."""
    none = None, np.ones_like(errors)
    try:
        vectors = [chain_vectors(estimate) for estimate in estimates]
    except InputError:
        return none
    chains = {}
    for chain in CHAINS:
        stack = np.array([v for per in vectors for (c, _), v in per.items() if c == chain])
        stack = stack[np.isfinite(stack).all(axis=1)] if len(stack) else stack
        if len(stack) < MIN_CHAINS:
            return none
        chains[chain] = {
            "mean": [float(f"{v:.6g}") for v in stack.mean(axis=0)],
            "precision": [
                [float(f"{v:.6g}") for v in row] for row in np.linalg.pinv(np.cov(stack.T))
            ],
        }
    distance = np.array([_distances(per, chains) for per in vectors])
    slopes = {}
    for joints in CHAINS.values():
        for joint in joints:
            columns = [i for i, j in enumerate(_JOINTS) if j == joint]
            d, e = distance[:, columns].ravel(), errors[:, columns].ravel()
            ok = np.isfinite(d) & np.isfinite(e)
            slope, intercept = theilslopes(e[ok], d[ok])[:2] if ok.sum() >= MIN_CHAINS else (0, 0)
            slopes[joint] = (
                float(f"{slope / intercept:.6g}") if slope > 0 and intercept > 0 else 0.0
            )
    return {"chains": chains, "slopes": slopes}, _widened(distance, slopes)


def coverage(errors, radii, factors=1.0):
    """Share of errors within ``factors`` x their radius (pairs with a nan left out).

    Parameters
    ----------
    errors, radii : array_like
        Of one shape (broadcastable).
    factors : float or (k,) float

    Returns
    -------
    float or (k,) float
        ``nan`` when no pair is finite.

    Examples
    --------
    >>> coverage([1.0, 2.0, 3.0, np.nan], [2.0, 2.0, 2.0, 2.0], [1.0, 2.0])
    array([0.66666667, 1.        ])
    """
    errors, radii = np.broadcast_arrays(np.asarray(errors, float), np.asarray(radii, float))
    ok = np.isfinite(errors) & np.isfinite(radii)
    factors = np.asarray(factors, dtype=np.float64)
    if not ok.any():
        return np.full(factors.shape, np.nan)[()]
    within = errors[ok] <= np.multiply.outer(factors, radii[ok])
    return within.mean(axis=-1)[()]


def load_table(table=None):
    """A calibration table: the given dict, the JSON file at a path, or the shipped one.

    Raises
    ------
    InputError
        Not a table of :func:`fit_table`'s shape, or an unreadable file.
    """
    if table is None:
        return _shipped_table()
    if isinstance(table, (str, Path)):
        try:
            table = json.loads(Path(table).read_text())
        except (OSError, ValueError) as exc:
            raise InputError(
                f"expected an uncertainty table (JSON) at {table}, got {exc}"
            ) from None
    if not (
        isinstance(table, dict)
        and isinstance(table.get("levels"), list)
        and isinstance(table.get("methods"), dict)
    ):
        keys = sorted(table) if isinstance(table, dict) else type(table).__name__
        raise InputError(f"expected an uncertainty table with levels and methods, got {keys}")
    for method, entry in table["methods"].items():
        if not (
            isinstance(entry, dict)
            and entry.get("scale") in ("stature", "mm")
            and isinstance(entry.get("markers"), dict)
        ):
            raise InputError(
                f"expected the table entry of {method!r} with markers and a scale 'stature' "
                f"or 'mm', got {entry!r:.80}"
            )
    return table


@functools.cache
def _shipped_table():
    path = importlib.resources.files("geomark") / "data" / "uncertainty.json"
    return load_table(json.loads(path.read_text()))


def _stature_mm(markers):
    """The stature an estimate's frame holds, in mm; nan when it holds none."""
    stature = markers.frame.get("stature")
    if isinstance(stature, bool) or not isinstance(stature, (int, float)):
        return np.nan
    return float(stature) * mm_per_unit(markers.units)


def _quantiles(errors, levels):
    """The split-conformal quantiles of ``errors``: the ceil((n + 1) q)-th smallest (at most
    the largest), so a new marker of the same population falls within with probability at
    least q; to 6 significant digits, far finer than 12-200 subjects can pin them."""
    errors = np.sort(errors)
    ranks = np.minimum(np.ceil((len(errors) + 1) * np.asarray(levels)).astype(int), len(errors))
    return [float(f"{v:.6g}") for v in errors[ranks - 1]]


def _subsets(terms):
    """Every subset of ``terms``, each in their order, the empty one too."""
    return [c for n in range(len(terms) + 1) for c in itertools.combinations(terms, n)]


def _enclosed(markers, points, stature):
    """(13,) bool : is each marker surrounded by the surface in its horizontal section?

    ``markers`` and ``points`` in the CAESAR frame (z up), mm; a marker not
    given is not enclosed.
    """
    band, reach = ENCLOSURE_BAND * stature, ENCLOSURE_REACH * stature
    band_of = _height_bands(points[:, 2], band)
    out = np.zeros(len(markers), dtype=bool)
    for i, marker in enumerate(markers):
        near = points[band_of(marker[2] - band, marker[2] + band)] - marker
        near = near[np.hypot(near[:, 0], near[:, 1]) < reach]
        angle = np.arctan2(near[:, 1], near[:, 0])
        sectors = np.floor((angle + np.pi) / (2 * np.pi) * SECTORS).astype(int) % SECTORS
        out[i] = len(np.unique(sectors)) >= ENCLOSED_SECTORS
    return out
