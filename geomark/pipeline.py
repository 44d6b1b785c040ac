"""The stages of marker estimation: plain functions with typed, frozen results.

A method is a composition of these stages (:class:`geomark.estimate.Maier2011`
is one), so a notebook can run any of them alone, look at its result, and
hand a replacement to the next::

    scan → preprocess → project ─┬→ hull ───→ skeleton ───────┐
                                 │    │ prunes the centres     ↓
                                 └→ segment (× n_runs) ─────→ label (× n_runs)
                                                               ↓ mean of the runs
                                                  MarkerSet ← lift

=============  ========================================  =========================
stage          function                                  result
=============  ========================================  =========================
preprocess     :func:`preprocess` (prepare_scan)         :class:`PreparedScan`
project        :func:`project` (PCA, thesis §3.3.1)      :class:`Projection`
hull           :func:`hull` (alpha hull, §3.3.3)         :class:`Hull`
skeleton       :func:`skeleton` (medial axis)            :class:`SkeletonGraph`
segment        :func:`segment` (SOM or any clusterer)    :class:`Segmentation`
label          :func:`label` (rules, §3.3.4)             :class:`Labelling`
lift           :func:`lift` (depth, back to 3-D)         :class:`Lift`
=============  ========================================  =========================

:class:`Stages` holds them all for one estimate.

The 3-D method (:class:`geomark.estimate.Geomark`) composes a shorter chain
on the prepared scan itself, :class:`SolidStages` holding its results::

    scan → preprocess → take_apart → place_joints → check → MarkerSet

:func:`take_apart` finds legs, arms, trunk and head in horizontal sections
(:mod:`geomark.solid`), :func:`place_joints` the 13 markers on them.

Examples
--------
>>> import geomark as gm
>>> from geomark import pipeline
>>> from sklearn.cluster import KMeans
>>> prepared = pipeline.preprocess(gm.read_scan("data_samples/subject_001.ply"), rng=0)
>>> projection = pipeline.project(prepared)
>>> outline = pipeline.hull(projection.points2d)
>>> graph = pipeline.skeleton(outline)
>>> seg = pipeline.segment(projection.points2d, KMeans(n_clusters=22, n_init=1), outline, rng=0)
>>> labelling = pipeline.label(seg, graph, outline)
>>> lifted = pipeline.lift(labelling.to_array(), projection, outline)
>>> lifted.points.shape
(13, 3)
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import typing

import numpy as np
from sklearn.base import clone

from ._validation import check_points, check_rng
from .cluster import SOM1D, Forel, KMeansSegmenter, LitinskiiRomanov, LLESegmenter
from .errors import InputError, NotAHumanScanError
from .label import Labelling, as_rules, label_markers
from .label.params import check_number
from .markers import MARKER_NAMES, MarkerSet, lift_markers
from .plausibility import plausibility_flags
from .preprocess import PreparedScan, prepare_scan
from .project import CoronalFrame, coronal_frame, to_normalised
from .shape.hull import ALPHA, alpha_hull, fill_holes, prune_links, prune_nodes
from .shape.skeleton import SkeletonGraph, scanline_medial_axis, voronoi_medial_axis
from .solid import Parts, find_parts, joint_markers

#: The medial axes :func:`skeleton` can draw.
SKELETONS = {"scanline": scanline_medial_axis, "voronoi": voronoi_medial_axis}

#: A silhouette showing fewer of the five parts (head, two legs, two arms) is
#: refused rather than answered with mostly typical positions: a pole has a
#: "leg" and a "head" and nothing else.
MIN_PARTS = 3
PART_NAMES = ("head", "left_arm", "right_arm", "left_leg", "right_leg")

#: Segmenters that read their seed with :func:`geomark._validation.check_rng`
#: and so take the run's numpy Generator itself; any other is given a legacy
#: RandomState drawing from the same stream (what scikit-learn accepts).
GENERATOR_SEGMENTERS = (SOM1D, KMeansSegmenter, LLESegmenter, Forel, LitinskiiRomanov)


@dataclasses.dataclass(frozen=True)
class Projection:
    """The body in the thesis' normalised coronal space (:mod:`geomark.project`).

    Attributes
    ----------
    frame : CoronalFrame
    points : (n, 3) float
        Normalised height, lateral and depth of every body point.
    points2d : (n, 2) float
        Its first two columns: the coronal projection every 2-D stage works on.
    """

    frame: CoronalFrame
    points: np.ndarray
    points2d: np.ndarray


@dataclasses.dataclass(frozen=True)
class Hull:
    """The alpha hull of the projection.

    Attributes
    ----------
    polygon : shapely Polygon or MultiPolygon
        The hull, holes kept (the gaps closed off between arms and torso).
    solid : shapely Polygon or MultiPolygon
        The same with its holes filled: what the rays of the labelling rules
        follow, so that they do not stop at a closed-off gap.
    """

    polygon: object
    solid: object


@dataclasses.dataclass(frozen=True)
class Segmentation:
    """The centres of one segmenter run and which of them the hull keeps.

    Attributes
    ----------
    centres : (k, 2) float
        The segmenter's centres (SOM nodes, k-means centres, ...).
    links : (m, 2) int
        Lattice links between centres (the SOM's chain); none for a clusterer.
    centre_keep, link_keep : (k,) bool, (m,) bool
        Centres, and links' midpoints, inside the hull (thesis §3.3.3).
    """

    centres: np.ndarray
    links: np.ndarray
    centre_keep: np.ndarray
    link_keep: np.ndarray

    @property
    def kept(self):
        """(p, 2) float : the centres inside the hull."""
        return self.centres[self.centre_keep]


@dataclasses.dataclass(frozen=True)
class Lift:
    """The markers back in 3-D.

    Attributes
    ----------
    markers2d : (13, 2) float
        The markers lifted, normalised (height, lateral).
    points : (13, 3) float
        The same in the CAESAR frame, mm.
    flags : dict of str to list of str
        Flags the lift set (outside the hull, depth not measured near).
    """

    markers2d: np.ndarray
    points: np.ndarray
    flags: dict


@dataclasses.dataclass(frozen=True)
class Stages:
    """Every intermediate result of one estimate, stage by stage.

    Attributes
    ----------
    prepared : PreparedScan
    projection : Projection
    hull : Hull
    skeleton : SkeletonGraph
    runs : tuple of Run
        One per Monte-Carlo run of the segmenter.
    lift : Lift
    checks : dict of str to list of str
        The flags of the anatomy checks (:func:`check`) per marker.
    markers : MarkerSet
        The result, in the input's frame and units.
    seconds : dict of str to float
        Wall time of each stage (summed over runs).
    """

    prepared: PreparedScan
    projection: Projection
    hull: Hull
    skeleton: SkeletonGraph
    runs: tuple
    lift: Lift
    checks: dict
    markers: MarkerSet
    seconds: dict

    @property
    def frame(self):
        """CoronalFrame : the projection's frame."""
        return self.projection.frame

    @property
    def points2d(self):
        """(n, 2) float : the projected points."""
        return self.projection.points2d

    @property
    def segmentation(self):
        """Segmentation : the first run's."""
        return self.runs[0].segmentation

    @property
    def parts(self):
        """dict : the body parts the first run's labelling found."""
        return self.runs[0].labelling.parts

    @property
    def run_markers2d(self):
        """(n_runs, 13, 2) float : each run's markers, normalised."""
        return np.array([run.labelling.to_array() for run in self.runs])

    @property
    def markers2d(self):
        """(13, 2) float : the mean of the runs' markers, normalised."""
        return self.lift.markers2d

    @property
    def flags(self):
        """dict of str to list of str : the markers' flags."""
        return self.markers.flags

    def markers_of(self, runs, *, depth_radius=0.01):
        """The MarkerSet the mean of some of these ``runs`` gives, made as the
        estimate was (lift, anatomy checks, the input's frame): one SOM run's
        markers, or the mean of the first k.

        Parameters
        ----------
        runs : sequence of Run
        depth_radius : float
            The estimate's (see :func:`lift`).
        """
        markers2d = np.mean([run.labelling.to_array() for run in runs], axis=0)
        lifted = lift(markers2d, self.projection, self.hull, depth_radius=depth_radius)
        return marker_set(
            self.prepared, runs, lifted, checks=check(lifted, self.prepared),
            method=self.markers.method, scan=self.markers.scan,
        )  # fmt: skip


@dataclasses.dataclass(frozen=True)
class SolidStages:
    """Every intermediate result of one estimate of the 3-D method.

    Attributes
    ----------
    prepared : PreparedScan
    parts : geomark.solid.Parts
        The legs, arms, trunk and head (:func:`take_apart`).
    points : (13, 3) float
        The markers in the prepared scan's frame (CAESAR, mm).
    checks : dict of str to list of str
        The flags of the anatomy checks (:func:`check`) per marker.
    markers : MarkerSet
        The result, in the input's frame and units.
    seconds : dict of str to float
        Wall time of each stage.
    """

    prepared: PreparedScan
    parts: Parts
    points: np.ndarray
    checks: dict
    markers: MarkerSet
    seconds: dict

    @property
    def flags(self):
        """dict of str to list of str : the markers' flags."""
        return self.markers.flags


class Run(typing.NamedTuple):
    """One Monte-Carlo run: a segmentation and the labels it gave."""

    segmentation: Segmentation
    labelling: Labelling


def preprocess(scan, params=None, *, rng=None):
    """Millimetres, the CAESAR frame, floor at 0, platform and outliers removed.

    Parameters
    ----------
    scan : geomark.io.Scan or (n, 3) float
    params : dict, optional
        Keyword arguments of :func:`geomark.preprocess.prepare_scan`, checked
        by name.
    rng : int or numpy.random.Generator, optional

    Returns
    -------
    PreparedScan
    """
    accepted = set(inspect.signature(prepare_scan).parameters) - {"scan", "rng"}
    return prepare_scan(scan, rng=rng, **check_keywords(params, accepted, "preprocess_params"))


def project(prepared):
    """The body's coronal frame by PCA and its points in the normalised space.

    Parameters
    ----------
    prepared : PreparedScan

    Returns
    -------
    Projection
    """
    frame = coronal_frame(prepared.points)
    points = to_normalised(prepared.points, frame, with_depth=True)
    return Projection(frame, points, np.ascontiguousarray(points[:, :2]))


def hull(points2d, *, alpha=ALPHA, decimate=0.005):
    """The alpha hull of the projected points, with and without its holes.

    Parameters
    ----------
    points2d : (n, 2) float
    alpha : float
        Radius in normalised units, > 0 (thesis §3.3.3: 0.025).
    decimate : float or None
        Cell size of the interior thinning (see
        :func:`geomark.shape.hull.alpha_hull`), in (0, alpha / 2); None for
        the exact hull. At alpha / 5 it gave the exact polygon on every
        shipped sample and the same marker errors as alpha / 10 on a
        120-subject synthetic population (benchmarks/accuracy.py), in a sixth
        of the exact hull's time.

    Returns
    -------
    Hull
    """
    alpha = check_number(alpha, "alpha", 0, math.inf, open_low=True, open_high=True)
    if decimate is not None:
        check_number(decimate, "hull_decimate", 0, alpha / 2, open_low=True, open_high=True)
    polygon = alpha_hull(points2d, alpha=alpha, decimate=decimate)
    return Hull(polygon, fill_holes(polygon))


def skeleton(outline, *, kind="scanline", spacing=0.005):
    """The medial axis of the hull.

    Parameters
    ----------
    outline : Hull
    kind : {"scanline", "voronoi"}
        Scan lines (the thesis' choice) or pruned Voronoi.
    spacing : float
        Scan-line (or boundary resampling) spacing, normalised, > 0.

    Returns
    -------
    SkeletonGraph
    """
    if not isinstance(kind, str) or kind not in SKELETONS:
        raise InputError(f"expected skeleton one of {sorted(SKELETONS)}, got {kind!r}")
    spacing = check_number(spacing, "skeleton_spacing", 0, 1, open_low=True)
    return SKELETONS[kind](outline.polygon, spacing=spacing)


def segment(points2d, segmenter, outline, *, rng=None):
    """Centres of the projected points by a segmenter, pruned by the hull.

    Parameters
    ----------
    points2d : (n, 2) float
    segmenter : estimator
        Anything of the scikit-learn clusterer shape: ``fit(points2d)`` leaves
        ``cluster_centers_`` (k-means, ...) or ``nodes_`` (:class:`SOM1D`),
        and, for a lattice, ``links_``. A scikit-learn estimator is cloned
        and its ``random_state`` set from ``rng``; other objects are fitted
        as they are.
    outline : Hull
    rng : int or numpy.random.Generator, optional

    Returns
    -------
    Segmentation
    """
    fitted = _seeded(segmenter, check_rng(rng))
    if not callable(getattr(fitted, "fit", None)):
        raise InputError(
            f"expected a segmenter with a fit(points2d) method, got {type(segmenter).__name__}"
        )
    fitted.fit(points2d)
    centres = getattr(fitted, "cluster_centers_", getattr(fitted, "nodes_", None))
    if centres is None:
        raise InputError(
            f"expected the segmenter {type(segmenter).__name__} to set cluster_centers_ or "
            "nodes_ when fitted, got neither"
        )
    centres = check_points(centres, dim=2, name="segmenter centres")
    links = np.asarray(getattr(fitted, "links_", np.zeros((0, 2), dtype=np.intp)))
    polygon = outline.polygon
    return Segmentation(
        centres, links, prune_nodes(centres, polygon), prune_links(centres, links, polygon)
    )


def label(segmentation, graph, outline, rules=None):
    """The 13 markers in the coronal plane by the labelling rules.

    Parameters
    ----------
    segmentation : Segmentation
        Its kept centres are labelled.
    graph : SkeletonGraph
    outline : Hull
    rules : LabelRules or str, optional
        The rules or a preset's name; geomark's by default.

    Returns
    -------
    Labelling

    Raises
    ------
    NotAHumanScanError
        Fewer than :data:`MIN_PARTS` of the five body parts were found.
    """
    labelling = label_markers(segmentation.kept, graph, as_rules(rules), hull=outline.solid)
    return require_parts(labelling, graph)


def require_parts(labelling, graph):
    """``labelling``, unless it found fewer than :data:`MIN_PARTS` of the body's parts.

    Raises
    ------
    NotAHumanScanError
        Naming the parts found and where the skeleton's limbs end.
    """
    found = [name for name in PART_NAMES if name in labelling.parts]
    if len(found) < MIN_PARTS:
        ends = np.round(graph.nodes[graph.endpoints()], 2).tolist()
        raise NotAHumanScanError(
            "expected a standing body in CAESAR pose (head, legs apart, arms away from "
            f"the body), got only {', '.join(found) or 'no limbs'}: limbs end at {ends}"
        )
    return labelling


def lift(markers2d, projection, outline, *, depth_radius=0.01):
    """The markers in 3-D: depth from the body's points, then the CAESAR frame.

    Parameters
    ----------
    markers2d : (13, 2) float
        Normalised markers (a labelling's, or the mean of several).
    projection : Projection
    outline : Hull
        Markers outside its polygon are flagged.
    depth_radius : float
        Search radius of :func:`geomark.markers.marker_depths`, normalised, > 0.

    Returns
    -------
    Lift
    """
    markers2d = np.asarray(markers2d, dtype=np.float64)
    depth_radius = check_number(depth_radius, "depth_radius", 0, 1, open_low=True)
    points, flags = lift_markers(
        markers2d, projection.points, projection.frame, outline.polygon, radius=depth_radius
    )
    return Lift(markers2d, points, flags)


def take_apart(prepared):
    """The body's parts in 3-D (:func:`geomark.solid.find_parts`): legs, arms,
    trunk and head, from horizontal sections of the prepared scan."""
    return find_parts(prepared.points, prepared.stature)


def place_joints(parts, prepared):
    """The 13 markers from the body's 3-D parts (:func:`geomark.solid.joint_markers`):
    (13, 3) float in the prepared scan's frame, and their flags."""
    return joint_markers(parts, prepared.points)


def check(lifted, prepared):
    """Flags of the markers no real adult's anatomy allows (:mod:`geomark.plausibility`).

    Symmetry about the pelvis and the midline, segment lengths and ratios
    within what ANSUR II adults span, hips inside the pelvis, knees and
    ankles on different legs, shoulders level and below the top of the
    shoulder: a marker that fails one gets ``"implausible:<rule>"``, so a
    gross error is never silent.

    Parameters
    ----------
    lifted : Lift or (13, 3) float
        The markers, CAESAR frame, mm.
    prepared : PreparedScan
        The body points and stature the markers were found in.

    Returns
    -------
    dict of str to list of str
        Per marker name, its ``implausible:`` flags.
    """
    points = getattr(lifted, "points", lifted)
    return plausibility_flags(points, stature=prepared.stature, points=prepared.points)


def marker_set(prepared, runs, lifted, *, checks=None, method, scan="", seconds=0.0):
    """The MarkerSet of an estimate, in the input's frame and units.

    Its flags are every flag of any run's labelling, of the lift and of the
    anatomy ``checks`` (:func:`check`); see :func:`markers_in_input`.
    """
    sources = [run.labelling.flags for run in runs] + [lifted.flags, checks or {}]
    return markers_in_input(
        prepared, lifted.points, sources, method=method, scan=scan, seconds=seconds
    )


def markers_in_input(prepared, points, flag_sources, *, method, scan="", seconds=0.0):
    """13 markers found in a prepared scan, as a MarkerSet in the input's frame and units.

    Parameters
    ----------
    prepared : PreparedScan
    points : (13, 3) float
        The markers in the prepared scan's frame (CAESAR, mm).
    flag_sources : sequence of dict
        Flags per marker name; the MarkerSet's flags are their union.
    method, scan : str
    seconds : float

    Returns
    -------
    MarkerSet
        Its ``frame`` is the preprocessing's, with the ``stature`` and
        ``floor`` (in the input's units, along its ``up``) that features and
        evaluation read.
    """
    flags = {name: set() for name in MARKER_NAMES}
    for source in flag_sources:
        for name in MARKER_NAMES:
            flags[name].update(source.get(name, ()))
    frame = prepared.frame
    return MarkerSet.from_array(
        frame.to_input(points),
        flags={name: sorted(f) for name, f in flags.items()},
        units=prepared.units,
        method=method,
        scan=scan,
        frame=frame.to_dict()
        | {"stature": prepared.stature / frame.scale, "floor": float(frame.origin @ frame.up)},
        seconds=seconds,
    )


def _seeded(segmenter, rng):
    """A clone of a scikit-learn ``segmenter`` with its ``random_state`` drawn from ``rng``."""
    if not hasattr(segmenter, "get_params"):
        return segmenter
    seeded = clone(segmenter)
    if "random_state" in seeded.get_params(deep=False):
        is_own = isinstance(seeded, GENERATOR_SEGMENTERS)
        seeded.set_params(random_state=rng if is_own else np.random.RandomState(rng.bit_generator))
    return seeded


def check_keywords(params, accepted, name):
    """``params`` (a dict of keyword arguments, or None for none) if every key is accepted.

    Raises
    ------
    InputError
        Not a dict, or a key not in ``accepted``; the message lists them.
    """
    if params is None:
        return {}
    if not isinstance(params, dict):
        raise InputError(f"expected {name} as a dict, got {type(params).__name__}")
    unknown = sorted(set(params) - set(accepted), key=str)
    if unknown:
        raise InputError(f"expected {name} from {sorted(accepted)}, got {unknown}")
    return params
