"""Marker estimation from a body scan: the estimators and the registry of methods.

``estimate_markers(scan, method=...)`` looks the method up in
:data:`METHODS` and fits its estimator. :class:`Maier2011` is the thesis'
pipeline (§3.3) as a composition of the stages of :mod:`geomark.pipeline`:
preprocess, project, hull, skeleton, then per Monte-Carlo run segment (a
1-D SOM of 22 nodes by default) and label (one :class:`~geomark.label.LabelRules`),
and last the lift of the mean markers back to 3-D. Two methods compose it:

* ``"maier2011"``: the thesis - the SOM's nodes place the markers (rules
  :data:`~geomark.label.THESIS_RULES`); one SOM run varies with its seed by
  20-60 mm per marker, so the estimate is the mean of 10 runs (the
  thesis' Monte-Carlo mean, §4.2), each fitted to 20 000 of the points;
* ``"skeleton"`` (:data:`DEFAULT_METHOD`): geomark's rules
  (:data:`~geomark.label.GEOMARK_RULES`) - the markers from the medial axis
  and the hull; the SOM is not read, so the seed changes nothing.

The segmenter is the only random stage; ``n_runs`` repeats it (and the
labelling) with seeds drawn from ``rng`` and averages the markers.

New methods register with :func:`register_method`.
"""

from __future__ import annotations

import dataclasses
import time
import types

import numpy as np
from sklearn.base import BaseEstimator

from . import pipeline
from ._validation import check_positive_int, check_rng
from .cluster.som import SOM1D
from .errors import InputError
from .label import GEOMARK_RULES, RULE_NAMES, as_rules
from .shape.hull import ALPHA
from .uncertainty import with_uncertainty


def estimate_markers(scan, *, method=None, rng=None, return_stages=False, **params):
    """Estimate the 13 markers of a body scan.

    Parameters
    ----------
    scan : geomark.io.Scan or (n, 3) float
        The scan; a bare array is taken in millimetres unless its size says
        metres (see :func:`geomark.preprocess.prepare_scan`).
    method : str, optional
        A key of :data:`METHODS`; :data:`DEFAULT_METHOD` when not given.
    rng : int or numpy.random.Generator, optional
        Seed of every random choice; the same seed gives the same markers.
    return_stages : bool
        Also return the intermediate results (for :func:`geomark.viz.plot_stages`).
    **params
        Parameters of the method's estimator (e.g. ``n_runs=10``,
        ``segmenter=KMeans(n_clusters=22)``, see :class:`Maier2011`) and, by
        name, changes to the method's :class:`~geomark.label.LabelRules`
        (e.g. ``knee_height=0.25``).

    Returns
    -------
    MarkerSet, or (MarkerSet, Stages) when ``return_stages``
        Markers in the input's frame and units; the frame holds the stature
        and floor they were measured with.

    Raises
    ------
    NotAHumanScanError
        The cloud cannot be a standing person.
    InputError
        Unknown method or parameter, or a parameter out of its range.

    Examples
    --------
    >>> import geomark as gm
    >>> ms = gm.estimate_markers(gm.read_scan("data_samples/subject_001.ply"), rng=0)
    >>> ms.method, ms.units, len(ms.to_array())
    ('geomark', 'mm', 13)
    """
    method = DEFAULT_METHOD if method is None else method
    if not isinstance(method, str) or method not in METHODS:
        raise InputError(f"expected method one of {sorted(METHODS)}, got {method!r}")
    entry = METHODS[method]
    accepted = set(entry.estimator._get_param_names()) - {"random_state"}
    # rules by name only for an estimator that takes rules (golden's heights are its own)
    rule_names = RULE_NAMES if "rules" in accepted else ()
    rule_changes = {name: params.pop(name) for name in list(params) if name in rule_names}
    pipeline.check_keywords(params, accepted, f"parameters of {method!r}")
    params = {"name": entry.name} | dict(entry.params) | params
    if rule_changes:
        params["rules"] = as_rules(params.get("rules")).replace(**rule_changes)
    estimator = entry.estimator(random_state=rng, **params).fit(scan)
    return (estimator.markers_, estimator.stages_) if return_stages else estimator.markers_


def register_method(name, estimator, params=None, *, description):
    """Add a method to :data:`METHODS`; returns its :class:`Method`.

    Parameters
    ----------
    name : str
        What ``estimate_markers(method=...)`` and ``geomark estimate
        --method`` call it; not yet registered.
    estimator : type
        A :class:`MarkerEstimator` subclass.
    params : dict, optional
        The estimator parameters the method starts from (a preset).
    description : str
        One line for ``geomark methods``.

    Raises
    ------
    InputError
        A name already taken, an estimator that is not a MarkerEstimator, a
        description that is not one line.
    """
    if not isinstance(name, str) or not name or name in METHODS:
        raise InputError(f"expected a new method name (taken: {sorted(METHODS)}), got {name!r}")
    if not (isinstance(estimator, type) and issubclass(estimator, MarkerEstimator)):
        raise InputError(f"expected estimator as a MarkerEstimator subclass, got {estimator!r}")
    if not isinstance(description, str) or not description or "\n" in description:
        raise InputError(f"expected a one-line description, got {description!r}")
    pipeline.check_keywords(params, estimator._get_param_names(), f"parameters of {name!r}")
    method = Method(name, estimator, types.MappingProxyType(dict(params or {})), description)
    METHODS[name] = method
    return method


@dataclasses.dataclass(frozen=True)
class Method:
    """A registered marker estimation method: its ``name``, its ``estimator``
    (a :class:`MarkerEstimator` subclass), the estimator ``params`` it starts
    from (a read-only mapping) and a one-line ``description``."""

    name: str
    estimator: type
    params: types.MappingProxyType
    description: str


class MarkerEstimator(BaseEstimator):
    """Base of the marker estimators: scikit-learn-style ``fit(scan)``.

    Subclasses store their keyword-only parameters in ``__init__`` unchanged
    - among them ``name`` (what the markers' ``method`` says) and
    ``random_state`` - and implement ``_estimate(scan) -> Stages``; ``fit``
    stores ``stages_`` (a :class:`~geomark.pipeline.Stages`) and
    ``markers_`` (its :class:`~geomark.markers.MarkerSet`), with the
    calibrated 68 % radii of :mod:`geomark.uncertainty` when the estimator
    is a registered method with its preset parameters.
    """

    def fit(self, scan, y=None):
        """Estimate the markers of ``scan``; returns ``self``.

        Parameters
        ----------
        scan : geomark.io.Scan or (n, 3) float
        y : None
            Ignored (scikit-learn signature).
        """
        stages = self._estimate(scan)
        if self._is_preset():
            # the calibrated radii are those of the method as registered
            markers = with_uncertainty(stages.markers, points=getattr(stages, "prepared", None))
            stages = dataclasses.replace(stages, markers=markers)
        self.stages_ = stages
        self.markers_ = stages.markers
        return self

    def _is_preset(self):
        """Whether this is a registered method with its preset parameters."""
        method = METHODS.get(self.get_params().get("name"))
        if method is None or method.estimator is not type(self):
            return False
        preset = type(self)(**method.params).get_params() | {"name": method.name}
        ours = self.get_params()
        return all(ours[key] == preset[key] for key in preset if key != "random_state")


class Maier2011(MarkerEstimator):
    """The maier2011 estimator: the stages of :mod:`geomark.pipeline`, composed.

    Parameters
    ----------
    rules : LabelRules or str
        The labelling rules or a preset's name (``"thesis"``, ``"geomark"``).
    segmenter : estimator, optional
        Any clusterer of the scikit-learn shape (see
        :func:`geomark.pipeline.segment`), e.g. ``KMeans(n_clusters=22)``;
        by default ``SOM1D(n_nodes=n_nodes, **som_params)``.
    n_nodes : int
        Nodes of the default SOM (thesis §3.3.2: 22).
    som_params : dict, optional
        Further parameters of the default :class:`~geomark.cluster.SOM1D`.
    fit_sample : int or None
        Points the segmenter is fitted to, drawn afresh for every run (None:
        all of them). The SOM sees 12 000 samples in all, so 20 000 points
        lose it nothing and save it the pass over a 250 k-point scan.
    alpha : float
        Alpha-hull radius in normalised units (thesis §3.3.3: 0.025).
    hull_decimate : float or None
        See :func:`geomark.pipeline.hull`.
    skeleton : {"scanline", "voronoi"}
        Medial axis: scan lines (the thesis' choice) or pruned Voronoi.
    skeleton_spacing : float
        Scan-line (or boundary resampling) spacing, normalised units.
    depth_radius : float
        Search radius of :func:`geomark.markers.marker_depths`, normalised.
    n_runs : int
        Runs of the segmenter whose markers are averaged (the thesis' Monte
        Carlo: 10).
    preprocess_params : dict, optional
        Further keyword arguments of :func:`geomark.preprocess.prepare_scan`.
    name : str
        The markers' ``method``.
    random_state : int or numpy.random.Generator, optional
        Seed of every random choice.

    Attributes
    ----------
    stages_ : geomark.pipeline.Stages
    markers_ : MarkerSet

    Examples
    --------
    >>> Maier2011(n_runs=10).n_nodes
    22
    """

    def __init__(
        self,
        *,
        rules="thesis",
        segmenter=None,
        n_nodes=22,
        som_params=None,
        fit_sample=20_000,
        alpha=ALPHA,
        hull_decimate=0.005,
        skeleton="scanline",
        skeleton_spacing=0.005,
        depth_radius=0.01,
        n_runs=10,
        preprocess_params=None,
        name="maier2011",
        random_state=None,
    ):
        self.rules = rules
        self.segmenter = segmenter
        self.n_nodes = n_nodes
        self.som_params = som_params
        self.fit_sample = fit_sample
        self.alpha = alpha
        self.hull_decimate = hull_decimate
        self.skeleton = skeleton
        self.skeleton_spacing = skeleton_spacing
        self.depth_radius = depth_radius
        self.n_runs = n_runs
        self.preprocess_params = preprocess_params
        self.name = name
        self.random_state = random_state

    def _estimate(self, scan):
        start = time.perf_counter()
        rules = as_rules(self.rules)
        segmenter = self._segmenter()
        n_runs = check_positive_int(self.n_runs, "n_runs")
        fit_sample = (
            None if self.fit_sample is None else check_positive_int(self.fit_sample, "fit_sample")
        )
        rng = check_rng(self.random_state)
        # one independent stream per random stage, all drawn from rng
        prepare_rng, *run_rngs = (
            np.random.default_rng(seed) for seed in rng.integers(0, 2**63 - 1, size=1 + n_runs)
        )
        clock = _Clock()
        prepared, projection, outline, graph = silhouette_stages(self, scan, prepare_rng, clock)
        runs = []
        for run_rng in run_rngs:
            points2d = projection.points2d
            if fit_sample is not None and fit_sample < len(points2d):
                points2d = points2d[run_rng.choice(len(points2d), size=fit_sample, replace=False)]
            segmentation = pipeline.segment(points2d, segmenter, outline, rng=run_rng)
            clock.lap("segment")
            runs.append(
                pipeline.Run(segmentation, pipeline.label(segmentation, graph, outline, rules))
            )
            clock.lap("label")
        markers2d = np.mean([run.labelling.to_array() for run in runs], axis=0)
        lifted = pipeline.lift(markers2d, projection, outline, depth_radius=self.depth_radius)
        clock.lap("lift")
        checks = pipeline.check(lifted, prepared)
        clock.lap("check")
        markers = pipeline.marker_set(
            prepared,
            runs,
            lifted,
            checks=checks,
            method=self.name,
            scan=getattr(scan, "name", ""),
            seconds=time.perf_counter() - start,
        )
        return pipeline.Stages(
            prepared, projection, outline, graph, tuple(runs), lifted, checks, markers,
            clock.seconds,
        )  # fmt: skip

    def _segmenter(self):
        if self.segmenter is not None:
            if self.som_params is not None:
                raise InputError(
                    "expected som_params only with the default SOM segmenter, got both "
                    f"segmenter={self.segmenter!r} and som_params={self.som_params!r}"
                )
            return self.segmenter
        accepted = set(SOM1D._get_param_names()) - {"n_nodes", "random_state"}
        som_params = pipeline.check_keywords(self.som_params, accepted, "som_params")
        return SOM1D(n_nodes=self.n_nodes, **som_params)


class Geomark(MarkerEstimator):
    """The 3-D method: the markers from the body's parts in horizontal sections.

    Preprocess, then :func:`~geomark.pipeline.take_apart` (legs followed up
    from the feet, arms found beside the trunk and beyond the creases where
    they lie against it, the head above the neck) and
    :func:`~geomark.pipeline.place_joints` (each marker from its own part's
    geometry: section centres, the pelvis' width and depth, the shoulder's
    breadth and top, the arm's centre line), then the anatomy checks. No
    step reads the coronal silhouette, so arms pressed against the body or
    held in front of it are still found; no step is random.

    Parameters
    ----------
    preprocess_params : dict, optional
        Further keyword arguments of :func:`geomark.preprocess.prepare_scan`.
    name : str
        The markers' ``method``.
    random_state : int or numpy.random.Generator, optional
        Seed of preprocessing's random choices (its platform search).

    Examples
    --------
    >>> Geomark().name
    'geomark'
    """

    def __init__(self, *, preprocess_params=None, name="geomark", random_state=None):
        self.preprocess_params = preprocess_params
        self.name = name
        self.random_state = random_state

    def _estimate(self, scan):
        start = time.perf_counter()
        clock = _Clock()
        prepared = pipeline.preprocess(scan, self.preprocess_params, rng=self.random_state)
        clock.lap("preprocess")
        parts = pipeline.take_apart(prepared)
        clock.lap("parts")
        points, flags = pipeline.place_joints(parts, prepared)
        clock.lap("joints")
        checks = pipeline.check(points, prepared)
        clock.lap("check")
        markers = pipeline.markers_in_input(
            prepared, points, [flags, checks], method=self.name,
            scan=getattr(scan, "name", ""), seconds=time.perf_counter() - start,
        )  # fmt: skip
        return pipeline.SolidStages(prepared, parts, points, checks, markers, clock.seconds)


def silhouette_stages(estimator, scan, rng, clock):
    """Preprocess, project, hull and skeleton: the stages the 2-D methods share.

    ``estimator`` gives their parameters (``preprocess_params``, ``alpha``,
    ``hull_decimate``, ``skeleton``, ``skeleton_spacing``), ``rng`` seeds
    preprocessing and ``clock`` (a :class:`_Clock`) times each stage.

    Returns
    -------
    PreparedScan, Projection, Hull, SkeletonGraph
    """
    prepared = pipeline.preprocess(scan, estimator.preprocess_params, rng=rng)
    clock.lap("preprocess")
    projection = pipeline.project(prepared)
    clock.lap("project")
    outline = pipeline.hull(
        projection.points2d, alpha=estimator.alpha, decimate=estimator.hull_decimate
    )
    clock.lap("hull")
    graph = pipeline.skeleton(outline, kind=estimator.skeleton, spacing=estimator.skeleton_spacing)
    clock.lap("skeleton")
    return prepared, projection, outline, graph


#: Marker estimation methods by name (:func:`register_method` adds one);
#: ``estimate_markers(method=...)`` picks one.
METHODS = {}

register_method(
    "geomark",
    Geomark,
    description="3-D: the markers from the body's parts in horizontal sections of the scan",
)
register_method(
    "skeleton",
    Maier2011,
    {"rules": GEOMARK_RULES, "n_runs": 1, "fit_sample": None},
    description="geomark's rules: markers from the medial axis and the hull of the projection",
)
register_method(
    "maier2011",
    Maier2011,
    {},
    description="the thesis: markers from the nodes of a 22-node SOM, mean of 10 SOM runs",
)

#: What :func:`estimate_markers` and the command line use unless told.
DEFAULT_METHOD = "geomark"


class _Clock:
    """Wall time of consecutive stages, summed per stage name."""

    def __init__(self):
        self.seconds = {}
        self._last = time.perf_counter()

    def lap(self, name):
        now = time.perf_counter()
        self.seconds[name] = self.seconds.get(name, 0.0) + now - self._last
        self._last = now


# last: geomark.golden subclasses MarkerEstimator and times its stages with _Clock
from .golden import Golden  # noqa: E402

register_method(
    "golden",
    Golden,
    {},
    description="the thesis' no-SOM variant: markers at proportional heights on the skeleton",
)

# last: geomark.fit subclasses MarkerEstimator too (torch and anny are imported
# only when a fit runs)
from .fit import Fit  # noqa: E402

register_method(
    "fit",
    Fit,
    {},
    description="model fit: the anny body registered to the scan, markers off its landmarks (slow)",
)
