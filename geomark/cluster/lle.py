"""Segmentation by locally linear embedding (LLE) followed by k-means.

LLE writes each point as a weighted mix of its nearest neighbours and finds
low-dimensional coordinates that keep those weights, so regions joined only
through a narrow neck (an arm at the shoulder, a leg at the hip) pull apart
in the embedding and are easier to cut.  Its nearest-neighbour search and
eigen-decomposition make it slow on a whole scan, so it runs on a seeded
random sample (a fraction of the points, capped); k-means then clusters the
embedded sample and each cluster is reported by the mean of its points in
the input space, where the marker pipeline prunes and labels centres.
"""

from __future__ import annotations

import math

import numpy as np
from sklearn.base import BaseEstimator, ClusterMixin
from sklearn.cluster import KMeans
from sklearn.manifold import LocallyLinearEmbedding
from sklearn.utils.validation import validate_data

from .._validation import check_positive_int, check_rng
from ..errors import InputError
from ..label.params import check_number
from .forel import _sample
from .kmeans import _SEED_RANGE, _as_points, predict_nearest


def lle_centres(points, n_centres=22, *, rng=None, **params):
    """Centres of k-means clusters found in the LLE embedding of a sample of points.

    Parameters
    ----------
    points : (n, d) float
    n_centres : int
        Clusters (k-means in the embedding).
    rng : int, numpy.random.Generator, numpy.random.RandomState or None
        Seed of the sample, of the eigen-solver's start and of k-means.
    **params
        Further parameters of :class:`LLESegmenter`.

    Returns
    -------
    centres : (n_centres, d) float
        Each cluster's mean in the input space.
    labels : (n,) int
        Index of each point's nearest centre.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 300)
    >>> pts = np.column_stack([t, np.sin(6 * t)])
    >>> centres, labels = lle_centres(pts, 3, sample_fraction=1.0, rng=0)
    >>> centres.shape, labels.shape
    ((3, 2), (300,))
    """
    fitted = LLESegmenter(n_centres=n_centres, random_state=rng, **params)
    fitted.fit(_as_points(points))
    return fitted.cluster_centers_, fitted.labels_


class LLESegmenter(ClusterMixin, BaseEstimator):
    """LLE of a sample, k-means in the embedding, centres back in the input space.

    Parameters
    ----------
    n_centres : int
        Clusters; 22, the SOM's node count.
    sample_fraction : float
        Share of the points embedded, in (0, 1]: 0.025 (2.5 %, the share
        found workable on a whole scan).
    max_samples : int or None
        Cap on the sample (None: none): 5000, about 2 s of LLE; 2.5 % of a
        190 k-point scan is 4760.
    n_neighbors : int
        Neighbours per point of the LLE reconstruction, at least 2.  12 joins
        the sample into one neighbourhood graph at 2.5 % of a scan.
    n_components : int
        Dimensions of the embedding.
    reg : float
        scikit-learn's regularisation of the local Gram matrices (needed when
        ``n_neighbors`` exceeds the input dimension, as for 2-D points).
    n_init : int
        k-means restarts.
    random_state : int, numpy.random.Generator, numpy.random.RandomState or None
        Seed of the sample, the eigen-solver and k-means.

    Attributes
    ----------
    cluster_centers_ : (n_centres, d) float
        Mean of each cluster's sample points, in the input space.
    labels_ : (n,) int
        Nearest centre of each training point.
    sample_indices_ : (m,) int
        Rows of ``X`` embedded.
    embedding_ : (m, n_components) float
        Their LLE coordinates.
    sample_labels_ : (m,) int
        Their k-means clusters in the embedding.
    n_features_in_ : int

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 300)
    >>> pts = np.column_stack([t, np.sin(6 * t)])
    >>> lle = LLESegmenter(n_centres=4, sample_fraction=0.5, random_state=0).fit(pts)
    >>> lle.embedding_.shape
    (150, 2)
    """

    def __init__(
        self,
        *,
        n_centres=22,
        sample_fraction=0.025,
        max_samples=5000,
        n_neighbors=12,
        n_components=2,
        reg=1e-3,
        n_init=1,
        random_state=None,
    ):
        self.n_centres = n_centres
        self.sample_fraction = sample_fraction
        self.max_samples = max_samples
        self.n_neighbors = n_neighbors
        self.n_components = n_components
        self.reg = reg
        self.n_init = n_init
        self.random_state = random_state

    def fit(self, X, y=None):
        """Cluster ``X`` (n, d); ``y`` is ignored."""
        X = validate_data(self, X, dtype=np.float64)
        n_centres = check_positive_int(self.n_centres, "n_centres")
        n_neighbors = check_positive_int(self.n_neighbors, "n_neighbors")
        fraction = check_number(self.sample_fraction, "sample_fraction", 0, 1, open_low=True)
        rng = check_rng(self.random_state)
        size = math.ceil(fraction * len(X))
        if self.max_samples is not None:
            size = min(size, check_positive_int(self.max_samples, "max_samples"))
        sample = _sample(len(X), size, rng)
        if len(sample) <= max(n_neighbors, n_centres - 1) or n_neighbors < 2:
            raise InputError(
                f"expected n_samples > max(n_neighbors, n_centres - 1) and n_neighbors >= 2 "
                f"for the LLE sample, got n_samples={len(sample)}, n_neighbors={n_neighbors}, "
                f"n_centres={n_centres}"
            )
        seeds = rng.integers(_SEED_RANGE, size=2)
        embedding = LocallyLinearEmbedding(
            n_neighbors=n_neighbors,
            n_components=self.n_components,
            reg=self.reg,
            random_state=int(seeds[0]),
        ).fit_transform(X[sample])
        clusters = KMeans(n_clusters=n_centres, n_init=self.n_init, random_state=int(seeds[1]))
        sample_labels = clusters.fit_predict(embedding)
        counts = np.bincount(sample_labels, minlength=n_centres)[:, None]
        sums = np.zeros((n_centres, X.shape[1]))
        np.add.at(sums, sample_labels, X[sample])
        self.cluster_centers_ = sums / counts
        self.sample_indices_ = sample
        self.embedding_ = embedding
        self.sample_labels_ = sample_labels
        self.labels_ = predict_nearest(self, X)
        return self

    def predict(self, X):
        """Index of the nearest centre of each row of ``X``, (n,) int."""
        return predict_nearest(self, X)
