"""Tests of geomark.cluster.som: the vectorised 1-D SOM and its errors."""

import functools

import numpy as np
import pytest
from sklearn.utils.estimator_checks import estimator_checks_generator

from geomark.cluster import SOM1D, node_count_sweep, quantization_error, som_1d, topographic_error
from geomark.errors import InputError


def _segment(n=3000, seed=0):
    """Points uniform on the segment (0, 0)-(1, 0), a hair of lateral noise."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.random(n), 1e-3 * rng.standard_normal(n)])


def _contract_checks(*estimators):
    """scikit-learn's estimator checks, less the array-API one.

    SOM1D works on NumPy arrays only; scikit-learn's array-API check skips
    itself unless SCIPY_ARRAY_API is set, and a skip must not pass for a test.
    """
    for estimator in estimators:
        for est, check in estimator_checks_generator(estimator, legacy=True):
            name = (check.func if isinstance(check, functools.partial) else check).__name__
            if name != "check_array_api_input":
                yield pytest.param(est, check, id=f"{est!r}-{name}")


@pytest.mark.parametrize(
    ("estimator", "check"),
    list(_contract_checks(SOM1D(), SOM1D(n_nodes=5, init="random", random_state=0))),
)
def test_sklearn_contract(estimator, check):
    check(estimator)


def test_segment_nodes_ordered_and_even():
    points = _segment()
    nodes, labels = som_1d(points, n_nodes=10, rng=0)
    # Nodes of a converged map on a uniform segment sit near the centres of
    # ten equal cells: 0.05, 0.15, ..., 0.95.
    assert np.all(np.diff(nodes[:, 0]) > 0)
    np.testing.assert_allclose(nodes[:, 0], np.arange(10) / 10 + 0.05, atol=0.03)
    np.testing.assert_allclose(nodes[:, 1], 0.0, atol=5e-3)
    assert quantization_error(points, nodes) < 0.04  # ideal is 1/40 = 0.025
    assert topographic_error(points, nodes) < 0.01
    assert labels.shape == (len(points),)
    np.testing.assert_array_equal(labels, np.argmin(np.abs(points[:, :1] - nodes[:, 0]), axis=1))


def test_two_clusters_split_between_nodes():
    rng = np.random.default_rng(1)
    points = np.vstack(
        [rng.normal((0.0, 0.0), 0.01, (500, 2)), rng.normal((1.0, 0.0), 0.01, (500, 2))]
    )
    nodes, labels = som_1d(points, n_nodes=6, rng=0)
    near_a = np.linalg.norm(nodes - (0.0, 0.0), axis=1) < 0.1
    near_b = np.linalg.norm(nodes - (1.0, 0.0), axis=1) < 0.1
    # Both clusters get nodes, and the chain runs from one cluster to the other.
    assert near_a.any() and near_b.any()
    assert set(np.unique(labels[:500])).isdisjoint(np.unique(labels[500:]))
    assert np.all(np.diff(nodes[:, 0]) >= -1e-9)


def test_deterministic_for_a_seed():
    points = _segment(1000)
    a = som_1d(points, n_nodes=8, init="random", rng=3)
    b = som_1d(points, n_nodes=8, init="random", rng=np.random.default_rng(3))
    c = som_1d(points, n_nodes=8, init="random", rng=4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_estimator_matches_function():
    points = _segment(800)
    som = SOM1D(n_nodes=7, random_state=5).fit(points)
    nodes, labels = som_1d(points, n_nodes=7, rng=5)
    np.testing.assert_array_equal(som.nodes_, nodes)
    assert som.links_.tolist() == [[i, i + 1] for i in range(6)]
    np.testing.assert_array_equal(som.labels_, labels)
    np.testing.assert_array_equal(som.predict(points), labels)
    assert som.quantization_error_ == pytest.approx(quantization_error(points, nodes))
    assert som.topographic_error_ == pytest.approx(topographic_error(points, nodes))
    d = som.transform(points[:4])
    np.testing.assert_allclose(d, np.linalg.norm(points[:4, None] - nodes[None], axis=2))


def test_random_init_also_orders():
    nodes, _ = som_1d(_segment(), n_nodes=8, init="random", rng=2)
    steps = np.diff(nodes[:, 0])
    assert np.all(steps > 0) or np.all(steps < 0)


def test_errors_on_known_configurations():
    points = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    nodes = np.array([[0.0, 0.5], [1.0, 0.0], [2.0, 0.0]])
    assert quantization_error(points, nodes) == pytest.approx(0.5 / 3)
    assert topographic_error(points, nodes) == 0.0
    # Swapping nodes 1 and 2 breaks the chain: point (1, 0)'s two nearest
    # nodes are then (1, 0) at index 2 and (0, 0.5) at index 0.
    assert topographic_error(points, nodes[[0, 2, 1]]) == pytest.approx(1 / 3)


def test_node_count_sweep_shapes_and_trend():
    sweep = node_count_sweep(_segment(600), [3, 6, 12], n_runs=3, rng=0)
    assert list(sweep["n_nodes"]) == [3, 6, 12]
    assert np.all(np.diff(sweep["qe_mean"]) < 0)  # more nodes, smaller error
    assert all(sweep[k].shape == (3,) for k in ("qe_std", "te_mean", "te_std"))
    assert np.all(sweep["qe_std"] >= 0)


@pytest.mark.parametrize(
    "kwargs",
    [{"n_nodes": 0}, {"n_nodes": 2.5}, {"init": "kmeans"}, {"init": np.zeros((3, 2))}],
)
def test_bad_parameters_raise(kwargs):
    with pytest.raises(InputError, match="expected"):
        som_1d(_segment(50), **kwargs)


def test_bad_points_raise():
    with pytest.raises(InputError, match="expected"):
        som_1d(np.array([[0.0, np.nan], [1.0, 0.0]]))
