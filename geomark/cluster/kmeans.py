"""K-means centres of the projected body points, a thin layer over scikit-learn.

K-means places ``K`` centres at the means of the regions nearest them; it
knows nothing of the body's shape, so a centre can land in a concave gap of
the silhouette (under an arm, between the legs), which is why the marker
pipeline prunes centres outside the alpha hull.  The clustering itself is
:class:`sklearn.cluster.KMeans`; this module only adds geomark's seeding
(an int or a numpy Generator) and input checks, and the nearest-centre
``predict`` the other baselines of this package share.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from sklearn.base import BaseEstimator, ClusterMixin
from sklearn.cluster import KMeans
from sklearn.utils.validation import check_is_fitted, validate_data

from .._validation import check_points, check_positive_int, check_rng
from ..errors import InputError

#: Largest seed handed to scikit-learn, which wants a 32-bit one.
_SEED_RANGE = 2**31 - 1


def kmeans_centres(points, n_centres, *, rng=None, **params):
    """K-means centres of points (scikit-learn's Lloyd iteration, k-means++ start).

    Parameters
    ----------
    points : (n, d) float
        E.g. projected body points in the normalised space.
    n_centres : int
        ``K``, at most ``n``.
    rng : int, numpy.random.Generator, numpy.random.RandomState or None, optional
        Seed of the k-means++ initialisation.
    **params
        Further parameters of :class:`KMeansSegmenter` (``init``, ``n_init``,
        ``max_iter``, ``tol``).

    Returns
    -------
    centres : (n_centres, d) float
    labels : (n,) int
        Index of each point's centre.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [0.0, 0.1], [1.0, 0.0], [1.0, 0.1]])
    >>> centres, labels = kmeans_centres(pts, 2, rng=0)
    >>> sorted(centres[:, 0].tolist())
    [0.0, 1.0]
    """
    fitted = KMeansSegmenter(n_centres=n_centres, random_state=rng, **params).fit(
        _as_points(points)
    )
    return fitted.cluster_centers_, fitted.labels_


def kmeans_segmenter(n_centres=22, **params):
    """An unfitted :class:`KMeansSegmenter` with ``n_centres`` centres (registry factory)."""
    return KMeansSegmenter(n_centres=n_centres, **params)


class KMeansSegmenter(ClusterMixin, BaseEstimator):
    """K-means as a geomark segmenter: :class:`sklearn.cluster.KMeans` seeded from a Generator.

    Parameters
    ----------
    n_centres : int
        ``K``; 22, the SOM's node count, so the two are compared like for like.
    init : {"k-means++", "random"}
        Initialisation (scikit-learn's); "random" draws ``K`` data points, as
        the thesis describes.
    n_init : int
        Restarts, the best (lowest inertia) kept.
    max_iter : int
        Lloyd iterations per restart.
    tol : float
        scikit-learn's relative tolerance on the centres' movement.
    random_state : int, numpy.random.Generator, numpy.random.RandomState or None
        Seed; read with :func:`geomark._validation.check_rng`, which yields
        the 32-bit seed scikit-learn is given.

    Attributes
    ----------
    cluster_centers_ : (n_centres, d) float
    labels_ : (n,) int
        Centre of each training point.
    inertia_ : float
        Sum of squared distances of the points to their centres.
    n_iter_ : int
    n_features_in_ : int

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [0.0, 0.1], [1.0, 0.0], [1.0, 0.1]])
    >>> km = KMeansSegmenter(n_centres=2, random_state=0).fit(pts)
    >>> bool(km.predict([[0.9, 0.0]])[0] == km.labels_[2])
    True
    """

    def __init__(
        self, *, n_centres=22, init="k-means++", n_init=1, max_iter=300, tol=1e-4, random_state=None
    ):
        self.n_centres = n_centres
        self.init = init
        self.n_init = n_init
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state

    def fit(self, X, y=None):
        """Fit the centres to ``X`` (n, d); ``y`` is ignored."""
        X = validate_data(self, X, dtype=np.float64)
        n_centres = check_positive_int(self.n_centres, "n_centres")
        if n_centres > len(X):
            raise InputError(
                f"expected n_centres <= n_samples, got n_centres={n_centres} and n_samples={len(X)}"
            )
        seed = int(check_rng(self.random_state).integers(_SEED_RANGE))
        fitted = KMeans(
            n_clusters=n_centres,
            init=self.init,
            n_init=self.n_init,
            max_iter=self.max_iter,
            tol=self.tol,
            random_state=seed,
        ).fit(X)
        self.cluster_centers_ = fitted.cluster_centers_
        self.labels_ = fitted.labels_
        self.inertia_ = float(fitted.inertia_)
        self.n_iter_ = int(fitted.n_iter_)
        return self

    def predict(self, X):
        """Index of the nearest centre of each row of ``X``, (n,) int."""
        return predict_nearest(self, X)


def predict_nearest(estimator, X):
    """Index of the nearest of a fitted ``estimator``'s ``cluster_centers_`` to each row of X.

    The ``predict`` of every centre-based segmenter in this package.
    """
    check_is_fitted(estimator)
    X = validate_data(estimator, X, dtype=np.float64, reset=False)
    return cKDTree(estimator.cluster_centers_).query(X)[1].astype(np.intp)


def _as_points(points):
    shape = np.shape(points)
    return check_points(points, dim=shape[1] if len(shape) == 2 else 2)
