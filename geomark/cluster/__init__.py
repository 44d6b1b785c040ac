"""Clustering of projected body points: the 1-D SOM of maier2011 and baselines.

:data:`SEGMENTERS` names a factory per segmenter, ``f(n_centres=22, **params)``
returning an unfitted scikit-learn estimator that
:func:`geomark.pipeline.segment` can fit:

=========  ==========================================  ===============================
name       estimator                                   ``n_centres``
=========  ==========================================  ===============================
"som"      :class:`SOM1D` (the thesis' method)         nodes of the chain
"kmeans"   :class:`KMeansSegmenter`                    centres
"lle"      :class:`LLESegmenter` (LLE, then k-means)   clusters in the embedding
"lr"       :class:`LitinskiiRomanov`                   ignored: set by ``threshold``
"forel"    :class:`Forel`                              ignored: set by ``radius``
=========  ==========================================  ===============================

The threshold-driven two accept ``n_centres`` and ignore it; their default
threshold and radius (:data:`LR_THRESHOLD`, :data:`FOREL_RADIUS`, normalised
body units) gave 20-26 clusters on the six projected sample scans, the
range of the SOM's 22 nodes.
"""

from .forel import (
    FOREL_RADIUS,
    LR_THRESHOLD,
    Forel,
    LitinskiiRomanov,
    forel_centres,
    lr_centres,
    threshold_sweep,
)
from .kmeans import KMeansSegmenter, kmeans_centres, kmeans_segmenter
from .lle import LLESegmenter, lle_centres
from .som import SOM1D, node_count_sweep, quantization_error, som_1d, topographic_error


def _som(n_centres=22, **params):
    return SOM1D(n_nodes=n_centres, **params)


def _lle(n_centres=22, **params):
    return LLESegmenter(n_centres=n_centres, **params)


def _lr(n_centres=22, **params):
    return LitinskiiRomanov(**params)


def _forel(n_centres=22, **params):
    return Forel(**params)


#: Segmenter name -> factory ``f(n_centres=22, **params)`` of an unfitted estimator.
SEGMENTERS = {"som": _som, "kmeans": kmeans_segmenter, "lle": _lle, "lr": _lr, "forel": _forel}

__all__ = [
    "FOREL_RADIUS",
    "LR_THRESHOLD",
    "SEGMENTERS",
    "SOM1D",
    "Forel",
    "KMeansSegmenter",
    "LLESegmenter",
    "LitinskiiRomanov",
    "forel_centres",
    "kmeans_centres",
    "kmeans_segmenter",
    "lr_centres",
    "lle_centres",
    "node_count_sweep",
    "quantization_error",
    "som_1d",
    "threshold_sweep",
    "topographic_error",
]
