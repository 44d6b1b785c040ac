"""The FOREL family: classic FOREL and the neural variant of Litinskii and Romanov.

Both are driven by a distance rather than a number of clusters.  Classic
FOREL (FORmal ELement) drops a sphere of radius ``R`` on a random data point,
moves it to the centre of gravity of the points inside until that stops
changing, takes those points out as one cluster ("taxon") and starts again on
what is left.

Litinskii and Romanov give every point a neuron linked to the others within
a threshold ``T`` by the weight (thesis eq. 2)

    w_ij = T^2 / (D_ij^2 + T^2)   if D_ij <= T, else 0,

start each neuron at the summed weight of its links, ``S_i(0) = sum_j w_ij``
(eq. 3, the sum includes ``w_ii = 1``), and let activity flow along the
links (eq. 4)

    S_i(t + 1) = S_i(t) + alpha sum_j w_ij (S_i(t) - S_j(t)),

a neuron whose activity drops below zero being set to 0 and dropped.  A
neuron richer than its neighbours gains, so activity drains from the edges
of a dense region into its middle until the surviving neurons are more than
``T`` apart; those neurons' data points are the cluster centres.

The thesis built the dense ``N x N`` distance matrix.  Here the links come
from a k-d tree (:class:`scipy.spatial.cKDTree`) as a sparse matrix, each
step of eq. 4 is a sparse product or two, and the matrix is cut down to the
living neurons as they die, so the cost is the number of links,
``~ N^2 pi T^2 / area``, not ``N^2``.  At the threshold that segments a body
that is still quadratic in ``N``, so :func:`lr_centres` works on a
seeded random sample of the points (``max_samples``) and labels every point
by its nearest centre.

:func:`threshold_sweep` counts the clusters over a range of radii, the
thesis' way of reading the number of clusters off the plateaus of that curve.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse
from scipy.spatial import cKDTree
from sklearn.base import BaseEstimator, ClusterMixin
from sklearn.utils.validation import validate_data

from .._validation import check_positive_int, check_rng
from ..errors import InputError
from ..label.params import check_number
from .kmeans import _as_points, predict_nearest

#: Default sphere radius of FOREL, normalised body units (height 0..1).  On
#: the six projected data_samples scans it gave 20-25 clusters (three seeds
#: each; docs/segmenters.md).
FOREL_RADIUS = 0.095
#: Default threshold of Litinskii-Romanov, normalised body units.  On the
#: six projected data_samples scans it gave 22-26 clusters (three seeds each).
LR_THRESHOLD = 0.065
#: Default sample size of Litinskii-Romanov: at the default threshold about
#: 5 x 10^5 links, under a second per body.
LR_MAX_SAMPLES = 5000
#: The default rate of eq. 4 is this over ``1 + max_i sum_j w_ij`` (sums over
#: the living neurons, at each step): no neuron's activity moves by more than
#: half its largest gap to a neighbour in one step.
_RATE = 0.5


def forel_centres(points, radius=FOREL_RADIUS, *, centre="point", max_iter=100, rng=None):
    """Classic FOREL clustering: spheres of ``radius`` moved to their centre of gravity.

    Parameters
    ----------
    points : (n, d) float
    radius : float
        Sphere radius ``R``, > 0, in the points' units.
    centre : {"point", "mean"}
        What represents a taxon: its data point nearest its centre of
        gravity (a "central data point", on the body by construction), or
        the centre of gravity itself, which on a concave silhouette can fall
        off the body (in the gap under an arm).
    max_iter : int
        Cap on the moves of one sphere; the flat-kernel mean shift stops on
        its own after a few (the set of points inside stops changing).
    rng : int, numpy.random.Generator, numpy.random.RandomState or None
        Seed of the order of the starting points.

    Returns
    -------
    centres : (k, d) float
        Each taxon's representative (see ``centre``).
    labels : (n,) int
        The taxon each point was taken out with, in the order they were found.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 0.0], [5.1, 0.0]])
    >>> centres, labels = forel_centres(pts, 1.0, centre="mean", rng=0)
    >>> sorted(centres[:, 0].round(2).tolist())
    [0.05, 5.05]
    """
    points = _as_points(points)
    fitted = Forel(radius=radius, centre=centre, max_iter=max_iter, random_state=rng).fit(points)
    return fitted.cluster_centers_, fitted.labels_


def lr_centres(
    points,
    threshold=LR_THRESHOLD,
    *,
    alpha=None,
    max_iter=1000,
    max_samples=LR_MAX_SAMPLES,
    rng=None,
):
    """Litinskii-Romanov clustering (thesis eqs. 2-4) on a sparse neighbourhood graph.

    Parameters
    ----------
    points : (n, d) float
    threshold : float
        ``T`` of eq. 2, > 0, in the points' units.
    alpha : float or None
        ``alpha`` of eq. 4, > 0, constant over the run; None adapts it at each
        step to ``0.5 / (1 + max_i sum_j w_ij)``, the sums over the living
        neurons, so that it grows as neurons die.
    max_iter : int
        Cap on the steps of eq. 4; it ends earlier when no activity changes.
    max_samples : int or None
        Work on this many points drawn at random (all if fewer, or None).
    rng : int, numpy.random.Generator, numpy.random.RandomState or None
        Seed of the sample.

    Returns
    -------
    centres : (k, d) float
        The data points of the surviving neurons, strongest first.
    labels : (n,) int
        Index of each point's nearest centre.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [5.0, 0.0], [5.1, 0.0]])
    >>> centres, labels = lr_centres(pts, 0.5)
    >>> centres.tolist(), labels.tolist()
    ([[0.1, 0.0], [5.0, 0.0]], [0, 0, 0, 1, 1])
    """
    points = _as_points(points)
    fitted = LitinskiiRomanov(
        threshold=threshold,
        alpha=alpha,
        max_iter=max_iter,
        max_samples=max_samples,
        random_state=rng,
    ).fit(points)
    return fitted.cluster_centers_, fitted.labels_


def threshold_sweep(points, thresholds, *, method="lr", rng=None, **params):
    """Number of clusters found at each threshold (the thesis' clusters-vs-radius curve).

    Parameters
    ----------
    points : (n, d) float
    thresholds : sequence of float
        ``T`` (Litinskii-Romanov) or ``R`` (FOREL) values, each > 0.
    method : {"lr", "forel"}
    rng : int, numpy.random.Generator, numpy.random.RandomState or None
        One seed, reused at every threshold, so that the curve reflects the
        threshold alone (same sample, same starting order).
    **params
        Further keyword arguments of :func:`lr_centres` or :func:`forel_centres`.

    Returns
    -------
    (m,) int
        Clusters per threshold.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 0.0], [5.1, 0.0]])
    >>> threshold_sweep(pts, [0.01, 1.0, 10.0]).tolist()
    [4, 2, 1]
    """
    if not isinstance(method, str) or method not in _SWEEPABLE:
        raise InputError(f"expected method one of {sorted(_SWEEPABLE)}, got {method!r}")
    points = _as_points(points)
    seed = int(check_rng(rng).integers(2**63 - 1))
    run = _SWEEPABLE[method]
    return np.array(
        [len(run(points, t, rng=seed, **params)[0]) for t in np.asarray(thresholds, dtype=float)],
        dtype=np.intp,
    )


class Forel(ClusterMixin, BaseEstimator):
    """Classic FOREL as a scikit-learn clusterer (wraps :func:`forel_centres`).

    Parameters
    ----------
    radius : float
        Sphere radius, > 0, in the units of ``X``.  The default,
        :data:`FOREL_RADIUS` = 0.095 normalised body units, gives about as
        many clusters on a projected standing body as the SOM has nodes (22).
    centre : {"point", "mean"}
        A taxon's representative: its data point nearest its centre of
        gravity, or the centre of gravity (see :func:`forel_centres`).
    max_iter : int
        Cap on the moves of one sphere.
    random_state : int, numpy.random.Generator, numpy.random.RandomState or None
        Seed of the starting points.

    Attributes
    ----------
    cluster_centers_ : (k, d) float
        The taxa's representatives.
    labels_ : (n,) int
        The taxon of each training point (which sphere took it out; not
        always its nearest centre, which :meth:`predict` gives).
    n_iter_ : int
        The most moves any one sphere made.
    n_features_in_ : int

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 0.0], [5.1, 0.0]])
    >>> Forel(radius=1.0, random_state=0).fit(pts).predict([[4.0, 0.0]]).shape
    (1,)
    """

    def __init__(self, *, radius=FOREL_RADIUS, centre="point", max_iter=100, random_state=None):
        self.radius = radius
        self.centre = centre
        self.max_iter = max_iter
        self.random_state = random_state

    def fit(self, X, y=None):
        """Cluster ``X`` (n, d); ``y`` is ignored."""
        X = validate_data(self, X, dtype=np.float64)
        self.cluster_centers_, self.labels_, self.n_iter_ = _taxa(
            X, self.radius, centre=self.centre, max_iter=self.max_iter, rng=self.random_state
        )
        return self

    def predict(self, X):
        """Index of the nearest centre of each row of ``X``, (n,) int."""
        return predict_nearest(self, X)


class LitinskiiRomanov(ClusterMixin, BaseEstimator):
    """Litinskii-Romanov clustering as a scikit-learn clusterer (see :func:`lr_centres`).

    Parameters
    ----------
    threshold : float
        ``T`` of eq. 2, > 0, in the units of ``X``.  The default,
        :data:`LR_THRESHOLD` = 0.065 normalised body units, gives about as
        many clusters on a projected standing body as the SOM has nodes (22).
    alpha : float or None
        ``alpha`` of eq. 4, constant; None adapts it to the living links at
        each step (see :func:`lr_centres`).
    max_iter : int
        Cap on the steps of eq. 4.
    max_samples : int or None
        Sample size (:data:`LR_MAX_SAMPLES`); None for every point.
    random_state : int, numpy.random.Generator, numpy.random.RandomState or None
        Seed of the sample.

    Attributes
    ----------
    cluster_centers_ : (k, d) float
        The data points of the surviving neurons (eq. 4 keeps data points as
        centres; no mean is taken), strongest first.
    center_indices_ : (k,) int
        Their rows in ``X``.
    activities_ : (k,) float
        Their final activities ``S_i``.
    labels_ : (n,) int
        Nearest centre of each training point.
    n_iter_ : int
        Steps of eq. 4 taken.
    n_features_in_ : int

    Notes
    -----
    The run stops when a step changes no activity: then no two survivors are
    linked, unless they are tied (duplicate points, or ``max_iter`` reached
    first).  Survivors still within ``T`` of a stronger one are then merged
    into it, so the centres are always more than ``T`` apart.

    Examples
    --------
    >>> pts = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [5.0, 0.0], [5.1, 0.0]])
    >>> LitinskiiRomanov(threshold=0.5).fit(pts).center_indices_.tolist()
    [1, 3]
    """

    def __init__(
        self,
        *,
        threshold=LR_THRESHOLD,
        alpha=None,
        max_iter=1000,
        max_samples=LR_MAX_SAMPLES,
        random_state=None,
    ):
        self.threshold = threshold
        self.alpha = alpha
        self.max_iter = max_iter
        self.max_samples = max_samples
        self.random_state = random_state

    def fit(self, X, y=None):
        """Cluster ``X`` (n, d); ``y`` is ignored."""
        X = validate_data(self, X, dtype=np.float64)
        threshold = _positive_number(self.threshold, "threshold")
        alpha = None if self.alpha is None else _positive_number(self.alpha, "alpha")
        max_iter = check_positive_int(self.max_iter, "max_iter")
        sample = _sample(len(X), self.max_samples, check_rng(self.random_state))
        survivors, activity, self.n_iter_ = _transmit(
            X[sample], threshold, alpha=alpha, max_iter=max_iter
        )
        self.center_indices_ = sample[survivors]
        self.activities_ = activity
        self.cluster_centers_ = X[self.center_indices_]
        self.labels_ = predict_nearest(self, X)
        return self

    def predict(self, X):
        """Index of the nearest centre of each row of ``X``, (n,) int."""
        return predict_nearest(self, X)


def _taxa(points, radius, *, centre, max_iter, rng):
    """FOREL's taxa: (representatives, labels, most moves of one sphere)."""
    radius = _positive_number(radius, "radius")
    max_iter = check_positive_int(max_iter, "max_iter")
    if not isinstance(centre, str) or centre not in ("point", "mean"):
        raise InputError(f"expected centre 'point' or 'mean', got {centre!r}")
    order = check_rng(rng).permutation(len(points))
    tree = cKDTree(points)
    labels = np.full(len(points), -1, dtype=np.intp)
    centres, most_moves = [], 0
    for start in order:
        if labels[start] >= 0:
            continue
        # The set inside determines the centre, so an unchanged set means a
        # converged sphere; the first set holds the start point at least, and
        # every later one is never empty (some point lies within R of a mean
        # of points within R).
        mean, members, moves = points[start], None, 0
        while moves < max_iter:
            inside = np.asarray(tree.query_ball_point(mean, radius, return_sorted=True))
            inside = inside[labels[inside] < 0]
            if members is not None and np.array_equal(inside, members):
                break
            members, moves = inside, moves + 1
            mean = points[members].mean(axis=0)
        labels[members] = len(centres)
        if centre == "point":
            mean = points[members[np.argmin(((points[members] - mean) ** 2).sum(axis=1))]]
        centres.append(mean)
        most_moves = max(most_moves, moves)
    return np.array(centres), labels, most_moves


def _transmit(points, threshold, *, alpha, max_iter):
    """Surviving neurons of eqs. 2-4: (indices strongest first, activities, steps)."""
    # Numbered by height, linked neurons have near numbers, which keeps the
    # sparse products in cache.
    order = np.argsort(points[:, 0], kind="stable")
    weights = _link_matrix(points[order], threshold)
    degree = weights @ np.ones(len(points))  # summed weight of the living links
    activity = 1.0 + degree  # eq. 3, w_ii = 1
    index = np.arange(len(points))  # row of weights -> height rank
    n_iter = 0
    while n_iter < max_iter:
        n_iter += 1
        alive = activity > 0
        # eq. 4 over the living neurons; the dead hold 0 and add nothing to W S
        change = activity * degree - weights @ activity
        change[~alive] = 0.0
        if not change.any():
            break
        # The adaptive rate follows the living links: a fixed one sized for the
        # crowded start leaves the last few near-equal rivals to separate
        # hundreds of times more slowly than they can.
        rate = _RATE / (1.0 + degree[alive].max()) if alpha is None else alpha
        activity = np.maximum(activity + rate * change, 0.0)
        living = activity > 0
        if np.count_nonzero(living) < np.count_nonzero(alive):
            if 2 * np.count_nonzero(living) < len(activity):
                # cut the matrix down to the living: the late steps cost little
                weights = weights[living][:, living]
                activity, index = activity[living], index[living]
                living = np.ones(len(activity), dtype=bool)
            degree = weights @ living.astype(np.float64)
    living = activity > 0
    survivors, activity = index[living], activity[living]
    # strongest first, ties to the lower row of the input
    strongest = np.lexsort((order[survivors], -activity))
    survivors, activity = survivors[strongest], activity[strongest]
    keep = _far_apart(points[order[survivors]], threshold)
    return order[survivors[keep]], activity[keep], n_iter


def _link_matrix(points, threshold):
    """Eq. 2's weights between distinct points within ``threshold``, sparse (n, n)."""
    pairs = cKDTree(points).query_pairs(threshold, output_type="ndarray")
    d2 = ((points[pairs[:, 0]] - points[pairs[:, 1]]) ** 2).sum(axis=1)
    w = threshold**2 / (d2 + threshold**2)
    n = len(points)
    links = scipy.sparse.coo_array(
        (np.concatenate([w, w]), (np.concatenate(pairs.T), np.concatenate(pairs.T[::-1]))),
        shape=(n, n),
    )
    # Each pair is listed once, so the conversion may skip its duplicate sums
    # (a sort of every row, the slow part).
    links.has_canonical_format = True
    return links.tocsr()


def _far_apart(centres, threshold):
    """Greedy pick, in the given order, of centres more than ``threshold`` from those kept."""
    keep = np.ones(len(centres), dtype=bool)
    for i, j in sorted(map(tuple, cKDTree(centres).query_pairs(threshold, output_type="ndarray"))):
        if keep[i]:
            keep[j] = False
    return keep


def _sample(n, max_samples, rng):
    """Sorted row indices of a random sample of at most ``max_samples`` of ``n`` rows."""
    if max_samples is None:
        return np.arange(n)
    max_samples = check_positive_int(max_samples, "max_samples")
    if n <= max_samples:
        return np.arange(n)
    return np.sort(rng.choice(n, size=max_samples, replace=False))


def _positive_number(value, name):
    return check_number(value, name, 0, math.inf, open_low=True, open_high=True)


_SWEEPABLE = {"lr": lr_centres, "forel": forel_centres}
