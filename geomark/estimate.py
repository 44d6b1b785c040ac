"""Marker estimation from a body scan: the maier2011 pipeline and its registry.

``estimate_markers(scan, method="maier2011")`` runs, in order (thesis §3.3):

1. :func:`geomark.preprocess.prepare_scan` - millimetres, CAESAR frame, floor
   at z = 0, platform and outliers removed;
2. :func:`geomark.project.coronal_frame` - PCA; the normalised coronal space;
3. :func:`geomark.cluster.som.som_1d` - a 1-D SOM of 22 nodes;
4. :func:`geomark.shape.hull.alpha_hull` - alpha hull, radius 0.025, and the
   pruning of nodes and lattice links outside it;
5. :func:`geomark.shape.skeleton.scanline_medial_axis` - the medial axis;
6. :func:`geomark.label.label_markers` - anthropometric rules and fill-ins;
7. :func:`geomark.markers.marker_depths` - back to 3-D, in the input's frame
   and units.

The SOM is the only random stage; ``n_runs`` repeats it (and the labelling)
with seeds drawn from ``rng`` and averages the markers, like the thesis' 10
Monte-Carlo runs per subject (§4.2).
"""

from __future__ import annotations

import time

import numpy as np
import shapely
from sklearn.base import BaseEstimator

from ._validation import check_rng
from .errors import InputError, NotAHumanScanError
from .label import label_markers
from .label import rules as _rules
from .markers import (
    FLAG_DEPTH_FALLBACK,
    FLAG_OUTSIDE_HULL,
    MARKER_NAMES,
    MarkerSet,
    marker_depths,
)
from .project import coronal_frame, from_normalised, to_normalised


def estimate_markers(scan, *, method="maier2011", rng=None, return_stages=False, **params):
    """Estimate the 13 markers of a body scan.

    Parameters
    ----------
    scan : geomark.io.Scan or (n, 3) float
        The scan; a bare array is taken in millimetres unless its size says
        metres (see :func:`geomark.preprocess.prepare_scan`).
    method : str
        A key of :data:`METHODS`.
    rng : int or numpy.random.Generator, optional
        Seed of every random choice; the same seed gives the same markers.
    return_stages : bool
        Also return the intermediate results (for :func:`geomark.viz.plot_stages`).
    **params
        Parameters of the method's estimator, e.g. ``n_nodes=22``,
        ``alpha=0.025``, ``n_runs=10`` (see :class:`Maier2011`).

    Returns
    -------
    MarkerSet, or (MarkerSet, dict) when ``return_stages``
        Markers in the input's frame and units.

    Raises
    ------
    NotAHumanScanError
        The cloud cannot be a standing person.
    InputError
        Unknown method or parameter.

    Examples
    --------
    >>> import geomark as gm
    >>> ms = gm.estimate_markers(gm.read_scan("data_samples/subject_001.ply"), rng=0)
    >>> ms.method, ms.units, len(ms.to_array())
    ('maier2011', 'mm', 13)
    """
    if method not in METHODS:
        raise InputError(f"expected method one of {sorted(METHODS)}, got {method!r}")
    estimator_class, preset = METHODS[method]
    try:
        estimator = estimator_class(random_state=rng, **(preset | params))
    except TypeError as exc:
        raise InputError(f"expected parameters of {method!r}, got {exc}") from None
    estimator.fit(scan)
    estimator.markers_.method = method
    return (estimator.markers_, estimator.stages_) if return_stages else estimator.markers_


def maier2011(
    scan,
    *,
    n_nodes=22,
    alpha=0.025,
    hull_decimate=0.005,
    skeleton="scanline",
    skeleton_spacing=0.005,
    knee_height=0.285,
    hip_height=0.52,
    ankle_height=0.039,
    leg_candidates="skeleton",
    hip_rule="width",
    arm_rule="proportions",
    arm_extension=_rules.ARM_EXTENSION,
    head_offset=0.07,
    shoulder_rule="axis",
    depth_radius=0.01,
    n_runs=1,
    som_params=None,
    preprocess_params=None,
    rng=None,
):
    """The maier2011 marker estimate of one scan, with its stages.

    Parameters
    ----------
    scan : geomark.io.Scan or (n, 3) float
    n_nodes : int
        SOM nodes (thesis §3.3.2: 22).
    alpha : float
        Alpha-hull radius in normalised units (thesis §3.3.3: 0.025).
    hull_decimate : float, optional
        Cell size (normalised) of the hull's interior thinning (see
        :func:`geomark.shape.hull.alpha_hull`): every point next to empty
        space is kept, one per cell elsewhere. At alpha / 5 it gave the exact
        polygon on every shipped sample, and the same marker errors as
        alpha / 10 on a 120-subject synthetic population
        (benchmarks/accuracy.py), in a sixth of the exact hull's time; None
        for the exact hull.
    skeleton : {"scanline", "voronoi"}
        Medial axis: scan lines (the thesis' choice) or pruned Voronoi.
    skeleton_spacing : float
        Scan-line (or boundary resampling) spacing, normalised units.
    knee_height, hip_height : float
        Normalised heights searched for the knees and hips (thesis §3.3.4).
    ankle_height : float or None
        Ankles at this normalised height on the leg's skeleton; None for the
        thesis' lowest SOM node (see :func:`geomark.label.label_markers`).
    leg_candidates : {"skeleton", "som"}
        See :func:`geomark.label.label_markers`.
    hip_rule : {"ankle_knee", "width"}
        Hips' lateral position from the ankle-knee line (thesis) or the
        body's width at hip height (see :func:`geomark.label.label_markers`).
    arm_rule : {"proportions", "som"}
        Elbows and wrists by segment proportions or, as in the thesis, from
        the arm's SOM nodes (see :func:`geomark.label.label_markers`).
    arm_extension : float
        See :func:`geomark.label.rules.arm_joints`.
    head_offset : float or None
        Head this far below the vertex on the skeleton; None for the thesis'
        mean of the two highest SOM nodes (see :func:`geomark.label.rules.head`).
    shoulder_rule : {"axis", "width", "som"}
        Shoulders from the arm's axis and the top of the shoulder, from the
        shoulders' width, or the thesis' top arm node (see
        :func:`geomark.label.label_markers`).
    depth_radius : float
        Search radius of :func:`geomark.markers.marker_depths`, normalised.
    n_runs : int
        Monte-Carlo runs of the SOM whose markers are averaged (thesis: 10).
    som_params, preprocess_params : dict, optional
        Further keyword arguments of :func:`geomark.cluster.som.som_1d` and
        :func:`geomark.preprocess.prepare_scan`.
    rng : int or numpy.random.Generator, optional

    Returns
    -------
    markers : MarkerSet
    stages : dict
        ``markers`` (the MarkerSet again), ``prepared``, ``frame``
        (CoronalFrame), ``points2d``, ``som_nodes``, ``som_links``,
        ``node_keep``, ``link_keep`` (of the first run), ``hull``,
        ``skeleton``, ``parts``, ``markers2d`` (13, 2), ``markers_caesar``
        (13, 3) mm, ``runs`` (n_runs, 13, 2), ``flags``, ``seconds`` (per
        stage).
    """
    from .cluster.som import som_1d
    from .preprocess import prepare_scan
    from .shape.hull import alpha_hull, fill_holes, prune_links, prune_nodes
    from .shape.skeleton import scanline_medial_axis, voronoi_medial_axis

    start = time.perf_counter()
    n_runs = _positive_int(n_runs, "n_runs")
    if skeleton not in ("scanline", "voronoi"):
        raise InputError(f"expected skeleton 'scanline' or 'voronoi', got {skeleton!r}")
    rng = check_rng(rng)
    # one independent stream per random stage, all drawn from rng
    prepare_rng, *run_rngs = (
        np.random.default_rng(seed) for seed in rng.integers(0, 2**63 - 1, size=1 + n_runs)
    )
    clock = _Clock()

    prepared = prepare_scan(scan, rng=prepare_rng, **(preprocess_params or {}))
    clock.lap("preprocess")
    frame = coronal_frame(prepared.points)
    projected = to_normalised(prepared.points, frame, with_depth=True)
    points2d = np.ascontiguousarray(projected[:, :2])
    clock.lap("project")
    hull = alpha_hull(points2d, alpha=alpha, decimate=hull_decimate)
    solid_hull = fill_holes(hull)
    clock.lap("hull")
    medial_axis = scanline_medial_axis if skeleton == "scanline" else voronoi_medial_axis
    graph = medial_axis(hull, spacing=skeleton_spacing)
    clock.lap("skeleton")

    runs, flags, first = [], {name: set() for name in MARKER_NAMES}, None
    for run_rng in run_rngs:
        nodes, _ = som_1d(points2d, n_nodes=n_nodes, rng=run_rng, **(som_params or {}))
        links = np.column_stack([np.arange(n_nodes - 1), np.arange(1, n_nodes)])
        node_keep = prune_nodes(nodes, hull)
        # thesis §3.3.3 cuts the lattice at links leaving the hull; the labels
        # here take body parts from the medial axis instead, so the pruned
        # links are reported (and drawn), not used
        link_keep = prune_links(nodes, links, hull)
        clock.lap("som")
        markers2d, run_flags, parts = label_markers(
            nodes[node_keep],
            graph.nodes,
            graph.edges,
            knee_height=knee_height,
            hip_height=hip_height,
            leg_candidates=leg_candidates,
            hip_rule=hip_rule,
            arm_extension=arm_extension,
            ankle_height=ankle_height,
            arm_rule=arm_rule,
            head_offset=head_offset,
            # rays to the top of the shoulder and the side of the hip must not
            # stop at a closed-off gap between arm and torso
            hull=solid_hull,
            shoulder_rule=shoulder_rule,
        )
        found = [name for name in _PART_NAMES if name in parts]
        if len(found) < MIN_PARTS:
            raise NotAHumanScanError(
                "expected a standing body in CAESAR pose (head, legs apart, arms away from "
                f"the body), got only {', '.join(found) or 'no limbs'}: limbs end at "
                f"{_limb_ends(graph)}"
            )
        runs.append(np.array([markers2d[name] for name in MARKER_NAMES]))
        for name in MARKER_NAMES:
            flags[name].update(run_flags[name])
        if first is None:
            first = {
                "som_nodes": nodes,
                "som_links": links,
                "node_keep": node_keep,
                "link_keep": link_keep,
                "parts": parts,
            }
        clock.lap("label")

    markers2d = np.mean(runs, axis=0)
    outside = ~shapely.contains_xy(hull, markers2d[:, 0], markers2d[:, 1])
    depth, fallback = marker_depths(
        markers2d + _DEPTH_PROBE, projected, radius=depth_radius, fractions=_DEPTH_FRACTION
    )
    # a marker with no points near it (a missing hand) takes its depth from
    # the same joint on the other side when that one was measured
    measured_twin = fallback & ~fallback[_TWIN]
    depth[measured_twin] = depth[_TWIN][measured_twin]
    for name, out, fell in zip(MARKER_NAMES, outside, fallback):
        if out:
            flags[name].add(FLAG_OUTSIDE_HULL)
        if fell:
            flags[name].add(FLAG_DEPTH_FALLBACK)
    caesar = from_normalised(markers2d, frame, depth=depth)
    clock.lap("lift")
    markers = MarkerSet.from_array(
        prepared.frame.to_input(caesar),
        flags={name: sorted(f) for name, f in flags.items()},
        units=prepared.units,
        method="maier2011",
        scan=getattr(scan, "name", ""),
        frame=prepared.frame.to_dict(),
        seconds=time.perf_counter() - start,
    )
    stages = {
        "markers": markers,
        "prepared": prepared,
        "frame": frame,
        "points2d": points2d,
        "hull": hull,
        "skeleton": graph,
        "markers2d": markers2d,
        "markers_caesar": caesar,
        "runs": np.array(runs),
        "flags": markers.flags,
        "seconds": clock.seconds,
        **first,
    }
    return markers, stages


class MarkerEstimator(BaseEstimator):
    """Base of the marker estimators: scikit-learn-style ``fit(scan)``.

    Subclasses store their keyword-only parameters in ``__init__``, set
    :attr:`method` and implement ``_estimate(scan) -> (MarkerSet, stages)``;
    ``fit`` stores ``markers_`` (a :class:`~geomark.markers.MarkerSet`) and
    ``stages_`` (a dict of intermediate results).
    """

    method = ""

    def fit(self, scan, y=None):
        """Estimate the markers of ``scan``; returns ``self``.

        Parameters
        ----------
        scan : geomark.io.Scan or (n, 3) float
        y : None
            Ignored (scikit-learn signature).
        """
        self.markers_, self.stages_ = self._estimate(scan)
        return self


class Maier2011(MarkerEstimator):
    """The maier2011 estimator; parameters as in :func:`maier2011`.

    ``random_state`` is the ``rng`` of :func:`maier2011`.

    Examples
    --------
    >>> Maier2011(n_runs=10).n_nodes
    22
    """

    method = "maier2011"

    def __init__(
        self,
        *,
        n_nodes=22,
        alpha=0.025,
        hull_decimate=0.005,
        skeleton="scanline",
        skeleton_spacing=0.005,
        knee_height=0.285,
        hip_height=0.52,
        ankle_height=0.039,
        leg_candidates="skeleton",
        hip_rule="width",
        arm_rule="proportions",
        arm_extension=_rules.ARM_EXTENSION,
        head_offset=0.07,
        shoulder_rule="axis",
        depth_radius=0.01,
        n_runs=1,
        som_params=None,
        preprocess_params=None,
        random_state=None,
    ):
        self.n_nodes = n_nodes
        self.alpha = alpha
        self.hull_decimate = hull_decimate
        self.skeleton = skeleton
        self.skeleton_spacing = skeleton_spacing
        self.knee_height = knee_height
        self.hip_height = hip_height
        self.ankle_height = ankle_height
        self.leg_candidates = leg_candidates
        self.hip_rule = hip_rule
        self.arm_rule = arm_rule
        self.arm_extension = arm_extension
        self.head_offset = head_offset
        self.shoulder_rule = shoulder_rule
        self.depth_radius = depth_radius
        self.n_runs = n_runs
        self.som_params = som_params
        self.preprocess_params = preprocess_params
        self.random_state = random_state

    def _estimate(self, scan):
        params = self.get_params()
        params["rng"] = params.pop("random_state")
        return maier2011(scan, **params)


#: The defaults of :class:`Maier2011` are the thesis pipeline with geomark's
#: refinements where the thesis' choices measure poorly: knees and hips are
#: searched at their mean heights in this normalised space (feet at 0, vertex
#: at 1) - 0.285 and 0.52 of stature (Drillis & Contini 1966: knee 0.285;
#: 0.288 and 0.519 measured on 40 geomark.synth calibration subjects with
#: landmark truth) instead of the thesis' 0.25 and 0.45, which lie ~60 and
#: ~120 mm below the joints - hips are placed from the pelvis' width rather
#: than the feet's spread, and ankles, head, shoulders, elbows and wrists
#: come from the medial axis rather than single SOM nodes. These parameters
#: undo all of that and follow thesis §3.3.4 literally:
#: ``Maier2011(**THESIS_RULES)`` or ``method="maier2011-thesis"``.
THESIS_RULES = {
    "knee_height": 0.25,
    "hip_height": 0.45,
    "hip_rule": "ankle_knee",
    "leg_candidates": "som",
    "ankle_height": None,
    "arm_rule": "som",
    "head_offset": None,
    "shoulder_rule": "som",
}

#: A silhouette showing fewer of the five parts (head, two legs, two arms) is
#: refused rather than answered with mostly typical positions: a pole has a
#: "leg" and a "head" and nothing else.
MIN_PARTS = 3
_PART_NAMES = ("head", "left_arm", "right_arm", "left_leg", "right_leg")

#: Marker estimation methods by name, ``estimate_markers(method=...)`` picks
#: one: the estimator class and the parameters it starts from.
METHODS = {
    "maier2011": (Maier2011, {}),
    "maier2011-thesis": (Maier2011, THESIS_RULES),
}


#: Where each marker's depth is measured, relative to the marker (normalised
#: height, lateral): at ankle height the foot reaches forward to the toes, so
#: the ankles take the depth of the shank just above the foot, under which
#: the ankle joint lies.
_DEPTH_PROBE = np.array(
    [(0.03, 0.0) if name.endswith("ankle") else (0.0, 0.0) for name in MARKER_NAMES]
)
#: Where each joint lies from the body's front (0) to its back (1) surface
#: at the marker (depth grows towards the back): means over 40 geomark.synth
#: calibration subjects with landmark truth (seed 123; std 0.01-0.06), in line
#: with anatomy - the hip joint centre lies well in front of the pelvis'
#: middle (0.22 of the pelvis width behind the ASIS, Bell et al., with the
#: buttocks behind), the malleoli in front of the Achilles tendon, the femoral
#: epicondyles behind the kneecap.
DEPTH_FRACTIONS = {
    "head": 0.5,
    "shoulder": 0.5,
    "elbow": 0.6,
    "wrist": 0.55,
    "hip": 0.28,
    "knee": 0.6,
    "ankle": 0.38,
}
#: Index of each marker's other-side twin (the head is its own).
_TWIN = np.array(
    [
        MARKER_NAMES.index(
            name.replace("left", "right") if "left" in name else name.replace("right", "left")
        )
        for name in MARKER_NAMES
    ]
)
_DEPTH_FRACTION = np.array([DEPTH_FRACTIONS[name.rpartition("_")[2]] for name in MARKER_NAMES])


class _Clock:
    """Wall time of consecutive stages, summed per stage name."""

    def __init__(self):
        self.seconds = {}
        self._last = time.perf_counter()

    def lap(self, name):
        now = time.perf_counter()
        self.seconds[name] = self.seconds.get(name, 0.0) + now - self._last
        self._last = now


def _positive_int(value, name):
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"expected {name} as a positive integer, got {value!r}")
    return int(value)


def _limb_ends(graph):
    degree = np.bincount(np.asarray(graph.edges).ravel(), minlength=len(graph.nodes))
    return np.round(np.asarray(graph.nodes)[degree == 1], 2).tolist()
