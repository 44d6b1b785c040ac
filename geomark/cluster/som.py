"""Functions dealing with the 1-D self-organising map (SOM) of maier2011.

The thesis fits a chain of 22 nodes to the projected body points with
Kohonen's online rule (its eqs. 36-39)

    w_j(n+1) = w_j(n) + eta(n) h_j,i(x)(n) (x(n) - w_j(n))
    eta(n) = 0.1 n^-0.1
    h_j,i(n) = exp(-d_j,i^2 / 2 sigma(n)^2)
    sigma(n) = sigma0 exp(-n / tau1)

with ``i(x)`` the node nearest the sample and ``d`` the distance between
nodes ``j`` and ``i`` in lattice units.  Here the rule is applied to
mini-batches of samples so that no Python loop runs per sample (see
:func:`som_1d`), and the map is scored by its quantisation error (eq. 34)
and topographic error (eq. 35).
"""

from __future__ import annotations

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted, validate_data

from .._validation import check_points, check_positive_int, check_rng
from ..errors import InputError

# Haykin's rule of thumb for the number of online steps (Neural Networks,
# 2nd ed., §9.4): ~1000 steps to order the map, then ~500 per node to converge.
_ORDERING_STEPS = 1000
_CONVERGENCE_STEPS_PER_NODE = 500
# Rows per block when measuring point-to-node distances: a (4096, 22) block
# stays in cache, which is several times faster than one big matrix.
_CHUNK = 4096


def som_1d(points, *, rng=None, **params):
    """Fit a 1-D self-organising map (a chain of nodes) to points.

    Parameters
    ----------
    points : (n, d) float
        Samples, e.g. projected body points in the thesis' normalised space.
    rng : int, numpy.random.Generator or None, optional
        Seed of the sample order (and of ``"random"`` initialisation).
    **params
        The parameters of :class:`SOM1D` (``n_nodes``, ``n_iter``, ``sigma0``,
        ``tau1``, ``learning_rate``, ``batch_size``, ``init``), with its
        defaults.

    Returns
    -------
    nodes : (n_nodes, d) float
        Node positions; consecutive nodes are linked, links ``(i, i + 1)``.
    labels : (n,) int
        Index of each point's nearest node.

    Notes
    -----
    A mini-batch of ``B`` samples stands for ``B`` consecutive online steps.
    With the best-matching nodes found at the start of the batch, node ``j``
    moves towards the neighbourhood-weighted mean ``m_j`` of the batch by the
    fraction ``1 - exp(-eta(n) sum_b h_jb)``.  For ``B = 1`` that is the online rule to
    first order; for larger batches it composes the ``B`` small online steps
    without ever overshooting ``m_j``.  Eta and sigma are taken at the middle
    step of the batch.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 500)[:, None]
    >>> nodes, labels = som_1d(np.hstack([t, 0 * t]), n_nodes=5, rng=0)
    >>> bool(np.all(np.diff(nodes[:, 0]) > 0))
    True
    """
    points = _as_points(points)
    accepted = set(SOM1D._get_param_names()) - {"random_state"}
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise InputError(f"expected SOM parameters from {sorted(accepted)}, got {unknown}")
    # the defaults are SOM1D's
    params = SOM1D(**params).get_params()
    del params["random_state"]
    nodes = _train(points, rng=rng, **params)
    return nodes, _nearest(points, nodes)[1]


def quantization_error(points, nodes):
    """Mean distance from each point to its nearest node (thesis eq. 34).

    Parameters
    ----------
    points : (n, d) float
    nodes : (k, d) float

    Returns
    -------
    float

    Examples
    --------
    >>> quantization_error([[0.0, 0.0], [2.0, 0.0]], [[0.0, 1.0], [2.0, 0.0]])
    0.5
    """
    points = _as_points(points)
    nodes = _as_nodes(nodes, points)
    return float(_nearest(points, nodes)[0].mean())


def topographic_error(points, nodes):
    """Fraction of points whose two nearest nodes are not lattice neighbours.

    Thesis eq. 35, for the 1-D lattice whose links are ``(i, i + 1)``.

    Parameters
    ----------
    points : (n, d) float
    nodes : (k, d) float, k >= 2
        Nodes in lattice order.

    Returns
    -------
    float

    Examples
    --------
    >>> topographic_error([[0.12, 0.0]], [[0.0, 0.0], [5.0, 0.0], [0.2, 0.0]])
    1.0
    """
    points = _as_points(points)
    nodes = _as_nodes(nodes, points)
    if len(nodes) < 2:
        raise InputError(f"expected at least 2 nodes for a topographic error, got {len(nodes)}")
    _, first, second = _nearest(points, nodes, two=True)
    return float(np.mean(np.abs(first - second) > 1))


def node_count_sweep(points, n_nodes_values, *, n_runs=10, rng=None, **som_params):
    """Quantisation and topographic error against the number of nodes.

    The thesis' Fig. 50 analysis: for each node count, fit ``n_runs`` maps
    with independent seeds and summarise their errors.

    Parameters
    ----------
    points : (n, d) float
    n_nodes_values : sequence of int
        Node counts to try.
    n_runs : int, optional
        Monte-Carlo runs per node count (the thesis uses 10).
    rng : int, numpy.random.Generator or None, optional
        Seed of all runs.
    **som_params
        Further keyword arguments of :func:`som_1d` (e.g. ``init="random"``).

    Returns
    -------
    dict of str to (m,) ndarray
        ``n_nodes``, ``qe_mean``, ``qe_std``, ``te_mean``, ``te_std``, one entry
        per node count.

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 200)[:, None]
    >>> sweep = node_count_sweep(np.hstack([t, t]), [4, 8], n_runs=2, rng=0)
    >>> bool(sweep["qe_mean"][1] < sweep["qe_mean"][0])
    True
    """
    points = _as_points(points)
    n_runs = check_positive_int(n_runs, "n_runs")
    counts = np.array([check_positive_int(k, "n_nodes") for k in n_nodes_values], dtype=np.int64)
    seeds = check_rng(rng).spawn(len(counts) * n_runs)
    qe = np.empty((len(counts), n_runs))
    te = np.empty((len(counts), n_runs))
    for i, k in enumerate(counts):
        for run in range(n_runs):
            nodes, _ = som_1d(points, n_nodes=int(k), rng=seeds[i * n_runs + run], **som_params)
            d1, first, second = _nearest(points, nodes, two=True)
            qe[i, run] = d1.mean()
            te[i, run] = np.mean(np.abs(first - second) > 1) if k > 1 else 0.0
    return {
        "n_nodes": counts,
        "qe_mean": qe.mean(axis=1),
        "qe_std": qe.std(axis=1),
        "te_mean": te.mean(axis=1),
        "te_std": te.std(axis=1),
    }


class SOM1D(TransformerMixin, BaseEstimator):
    """1-D self-organising map as a scikit-learn estimator (wraps :func:`som_1d`).

    Parameters
    ----------
    n_nodes : int
        Nodes of the chain; the thesis uses 22 (its Fig. 50 analysis).
    n_iter : int or None
        Online steps ``n`` of the thesis' eqs. 36-39, i.e. samples presented.  ``None`` uses
        ``1000 + 500 * n_nodes`` (Haykin's rule of thumb).
    sigma0 : float or None
        Initial neighbourhood width in lattice units; ``None`` uses
        ``n_nodes / 2`` (the lattice radius).
    tau1 : float or None
        Decay constant of the width sigma(n); ``None`` uses
        ``n_iter / (4 ln sigma0)`` (at least ``n_iter / 4``), so that sigma
        reaches one lattice unit a quarter of the way through (ordering) and
        the rest refines the fit.
    learning_rate : (2,) float
        ``(eta0, p)`` of ``eta(n) = eta0 n^p``; the thesis' ``(0.1, -0.1)``.
    batch_size : int
        Samples per vectorised update.
    init : {"pca", "random"} or (n_nodes, d) float
        ``"pca"`` spreads the nodes evenly along the first principal axis
        between its 2nd and 98th percentiles, node 0 at the low end;
        ``"random"`` starts from randomly drawn samples; an array is used as is.
    random_state : int, numpy.random.Generator, numpy.random.RandomState or None
        Seed; a RandomState (as scikit-learn passes) is turned into a seed.

    Attributes
    ----------
    nodes_ : (n_nodes, d) float
        Node positions in lattice order.
    links_ : (n_nodes - 1, 2) int
        The lattice's links ``(i, i + 1)``.
    labels_ : (n,) int
        Nearest node of each training sample.
    quantization_error_ : float
        Thesis eq. 34 on the training samples.
    topographic_error_ : float
        Thesis eq. 35 on the training samples (0 for a single node).
    n_features_in_ : int

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 300)[:, None]
    >>> som = SOM1D(n_nodes=6, random_state=0).fit(np.hstack([t, 0 * t]))
    >>> som.transform([[0.0, 0.0]]).shape
    (1, 6)
    """

    def __init__(
        self,
        *,
        n_nodes=22,
        n_iter=None,
        sigma0=None,
        tau1=None,
        learning_rate=(0.1, -0.1),
        batch_size=256,
        init="pca",
        random_state=None,
    ):
        self.n_nodes = n_nodes
        self.n_iter = n_iter
        self.sigma0 = sigma0
        self.tau1 = tau1
        self.learning_rate = learning_rate
        self.batch_size = batch_size
        self.init = init
        self.random_state = random_state

    def fit(self, X, y=None):
        """Fit the map to ``X`` (n, d); ``y`` is ignored."""
        X = validate_data(self, X, dtype=np.float64)
        params = self.get_params()
        nodes = _train(X, rng=check_rng(params.pop("random_state")), **params)
        d1, labels, second = _nearest(X, nodes, two=True)
        self.nodes_ = nodes
        self.links_ = np.column_stack([np.arange(len(nodes) - 1), np.arange(1, len(nodes))])
        self.labels_ = labels
        self.quantization_error_ = float(d1.mean())
        self.topographic_error_ = (
            float(np.mean(np.abs(labels - second) > 1)) if len(nodes) > 1 else 0.0
        )
        return self

    def predict(self, X):
        """Index of the nearest node of each row of ``X``, (n,) int."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return _nearest(X, self.nodes_)[1]

    def transform(self, X):
        """Distances from each row of ``X`` to every node, (n, n_nodes) float."""
        check_is_fitted(self)
        X = validate_data(self, X, dtype=np.float64, reset=False)
        return np.sqrt(_squared_distances(X, self.nodes_))


def _train(points, *, n_nodes, n_iter, sigma0, tau1, learning_rate, batch_size, init, rng):
    """Node positions of the map (the work of :func:`som_1d`, without labels)."""
    n_nodes = check_positive_int(n_nodes, "n_nodes")
    batch_size = check_positive_int(batch_size, "batch_size")
    if n_iter is None:
        n_iter = _ORDERING_STEPS + _CONVERGENCE_STEPS_PER_NODE * n_nodes
    n_iter = check_positive_int(n_iter, "n_iter")
    sigma0 = n_nodes / 2.0 if sigma0 is None else float(sigma0)
    if not sigma0 > 0:
        raise InputError(f"expected sigma0 > 0, got {sigma0}")
    if tau1 is None:
        # Small maps (sigma0 < e) have no ordering phase to speak of: decay
        # by e^-4 over the run.
        tau1 = n_iter / (4.0 * max(np.log(sigma0), 1.0))
    tau1 = float(tau1)
    if not tau1 > 0:
        raise InputError(f"expected tau1 > 0, got {tau1}")
    try:
        eta0, power = (float(v) for v in learning_rate)
    except (TypeError, ValueError):
        raise InputError(
            f"expected learning_rate as (eta0, power), got {learning_rate!r}"
        ) from None
    rng = check_rng(rng)

    nodes = _initial_nodes(points, n_nodes, init, rng)
    lattice = np.arange(n_nodes, dtype=np.float64)
    lattice_d2 = (lattice[:, None] - lattice[None, :]) ** 2
    order = rng.integers(0, len(points), size=n_iter)
    for start in range(0, n_iter, batch_size):
        batch = points[order[start : start + batch_size]]
        step = start + 0.5 * (len(batch) + 1)  # online steps count from n = 1
        eta = eta0 * step**power  # thesis eqs. 36-39
        sigma = max(sigma0 * np.exp(-step / tau1), 1e-6)  # the floor avoids 0/0
        winners = _nearest(batch, nodes)[1]
        h = np.exp(-lattice_d2[winners] / (2.0 * sigma**2))  # (B, n_nodes)
        weight = h.sum(axis=0)
        pulled = h.T @ batch
        rate = -np.expm1(-eta * weight)
        moving = weight > 0
        nodes[moving] += (rate[moving] / weight[moving])[:, None] * (
            pulled[moving] - weight[moving, None] * nodes[moving]
        )
    return nodes


def _initial_nodes(points, n_nodes, init, rng):
    if isinstance(init, str) and init == "pca":
        # A seeded subsample is plenty to find the main axis and keeps the
        # initialisation cheap on 250 k points.
        sample = points[rng.choice(len(points), size=min(len(points), 8192), replace=False)]
        centre = sample.mean(axis=0)
        _, _, vt = np.linalg.svd(sample - centre, full_matrices=False)
        axis = vt[0] * np.sign(vt[0][np.argmax(np.abs(vt[0]))])
        lo, hi = np.percentile((sample - centre) @ axis, [2.0, 98.0])
        return centre + np.linspace(lo, hi, n_nodes)[:, None] * axis
    if isinstance(init, str) and init == "random":
        return points[rng.integers(0, len(points), size=n_nodes)].copy()
    if isinstance(init, str):
        raise InputError(f"expected init 'pca', 'random' or an array, got {init!r}")
    nodes = np.array(init, dtype=np.float64)
    if nodes.shape != (n_nodes, points.shape[1]):
        raise InputError(
            f"expected init of shape {(n_nodes, points.shape[1])}, got shape {nodes.shape}"
        )
    return nodes


def _nearest(points, nodes, *, two=False):
    """Distance to and index of the nearest node (and the second nearest)."""
    n = len(points)
    dist = np.empty(n)
    first = np.empty(n, dtype=np.intp)
    second = np.empty(n, dtype=np.intp) if two else None
    # |x - w|^2 = |x|^2 + (|w|^2 - 2 x.w): the bracket alone ranks the nodes.
    scale, offset = -2.0 * nodes.T, (nodes**2).sum(axis=1)
    for start in range(0, n, _CHUNK):
        block = points[start : start + _CHUNK]
        score = block @ scale
        score += offset
        rows = np.arange(len(block))
        best = np.argmin(score, axis=1)
        stop = start + len(block)
        first[start:stop] = best
        dist[start:stop] = np.sqrt(np.maximum((block**2).sum(axis=1) + score[rows, best], 0.0))
        if two:
            score[rows, best] = np.inf
            second[start:stop] = np.argmin(score, axis=1)
    return (dist, first, second) if two else (dist, first)


def _squared_distances(points, nodes):
    d2 = (points**2).sum(axis=1)[:, None] - 2.0 * points @ nodes.T + (nodes**2).sum(axis=1)
    return np.maximum(d2, 0.0)  # clip the rounding below 0


def _as_points(points):
    shape = np.shape(points)
    return check_points(points, dim=shape[1] if len(shape) == 2 else 2)


def _as_nodes(nodes, points):
    return check_points(nodes, dim=points.shape[1], name="nodes")
