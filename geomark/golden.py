"""The golden estimator: the thesis' no-SOM variant (§5), as a composition of stages.

Near the end of the thesis' work a method was begun that drops the SOM:
markers at their approximate heights by the golden-section proportions,
snapped to the alpha-hull's skeleton - "significantly faster", never
evaluated. :class:`Golden` is that method: the stages of
:mod:`geomark.pipeline` up to the skeleton, as :class:`~geomark.estimate.Maier2011`
runs them, then :func:`geomark.label.golden.golden_markers` instead of a
segmenter and its labelling, then the lift to 3-D and the anatomy checks::

    scan → preprocess → project → hull → skeleton → golden_markers → lift → check

Nothing is random but the preprocessing's platform search, and no height is fitted:
how far proportions alone go is the point of the method.
"""

from __future__ import annotations

import time

import numpy as np

from . import pipeline
from ._validation import check_rng
from .estimate import MarkerEstimator, _Clock, silhouette_stages
from .label.golden import check_options, golden_markers
from .shape.hull import ALPHA


class Golden(MarkerEstimator):
    """The golden estimator: markers at proportional heights on the skeleton, no SOM.

    Parameters
    ----------
    heights : dict of str to float, optional
        Changes to the joints' heights, fractions of stature
        (:data:`geomark.label.golden.HEIGHTS`, e.g. ``{"knee": 0.28}``).
    arm_rule : {"hand", "height"}
        Elbows and wrists at their lengths along the arm from the hand, or at
        their heights (:data:`geomark.label.golden.ARM_RULES`).
    min_limb_length : float
        Skeleton limbs shorter than this (normalised) are spurs.
    alpha, hull_decimate, skeleton, skeleton_spacing, depth_radius, preprocess_params
        As for :class:`~geomark.estimate.Maier2011`.
    name : str
        The markers' ``method``.
    random_state : int or numpy.random.Generator, optional
        Seed of the preprocessing's random choices (its platform search).

    Attributes
    ----------
    stages_ : geomark.pipeline.Stages
        Its ``runs`` hold one run: an empty segmentation (there is no
        segmenter) and the labelling.
    markers_ : MarkerSet

    Examples
    --------
    >>> Golden().arm_rule
    'hand'
    """

    def __init__(
        self,
        *,
        heights=None,
        arm_rule="hand",
        min_limb_length=0.03,
        alpha=ALPHA,
        hull_decimate=0.005,
        skeleton="scanline",
        skeleton_spacing=0.005,
        depth_radius=0.01,
        preprocess_params=None,
        name="golden",
        random_state=None,
    ):
        self.heights = heights
        self.arm_rule = arm_rule
        self.min_limb_length = min_limb_length
        self.alpha = alpha
        self.hull_decimate = hull_decimate
        self.skeleton = skeleton
        self.skeleton_spacing = skeleton_spacing
        self.depth_radius = depth_radius
        self.preprocess_params = preprocess_params
        self.name = name
        self.random_state = random_state

    def _estimate(self, scan):
        start = time.perf_counter()
        # the options are checked before the scan is read, not after its hull
        heights, arm_rule, min_limb_length = check_options(
            self.heights, self.arm_rule, self.min_limb_length
        )
        rng = check_rng(self.random_state)
        clock = _Clock()
        prepared, projection, outline, graph = silhouette_stages(self, scan, rng, clock)
        labelling = golden_markers(
            graph, heights=heights, arm_rule=arm_rule, min_limb_length=min_limb_length
        )
        pipeline.require_parts(labelling, graph)
        clock.lap("label")
        runs = (pipeline.Run(_no_segmentation(), labelling),)
        lifted = pipeline.lift(
            labelling.to_array(), projection, outline, depth_radius=self.depth_radius
        )
        clock.lap("lift")
        checks = pipeline.check(lifted, prepared)
        clock.lap("check")
        markers = pipeline.marker_set(
            prepared, runs, lifted, checks=checks, method=self.name,
            scan=getattr(scan, "name", ""), seconds=time.perf_counter() - start,
        )  # fmt: skip
        return pipeline.Stages(
            prepared, projection, outline, graph, runs, lifted, checks, markers, clock.seconds
        )


def _no_segmentation():
    """The golden method's segmentation: no centres (it has no segmenter), so
    that its one run has the shape of a segmenter's (plot_stages draws none)."""
    empty = np.empty(0, dtype=bool)
    return pipeline.Segmentation(np.empty((0, 2)), np.empty((0, 2), dtype=np.intp), empty, empty)
