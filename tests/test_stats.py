"""Multivariate statistics against published values and independent references."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as scipy_stats
from sklearn.datasets import load_iris

from geomark import stats
from geomark.errors import InputError


@pytest.fixture(scope="module")
def setosa():
    x, y = load_iris(return_X_y=True)
    return x[y == 0]


def test_mardia_matches_the_published_iris_setosa_example(setosa):
    # Korkmaz, Goksuluk & Zararsiz (2014), "MVN: an R package for assessing
    # multivariate normality", R Journal 6(2): setosa, Mardia skewness
    # 25.6643 (p 0.1772), kurtosis 1.2950 (p 0.1953).
    skew, kurt = stats.mardia(setosa)
    assert skew.statistic == pytest.approx(25.66434452, abs=1e-6)
    assert skew.p_value == pytest.approx(0.17718588, abs=1e-6)
    assert kurt.statistic == pytest.approx(1.29499224, abs=1e-6)
    assert kurt.p_value == pytest.approx(0.19532291, abs=1e-6)
    assert skew.normal and kurt.normal


def test_henze_zirkler_matches_the_published_iris_setosa_example(setosa):
    # the same paper (and pingouin.multivariate_normality, an independent
    # implementation): HZ = 0.9488453, p = 0.04995356
    test = stats.henze_zirkler(setosa)
    assert test.statistic == pytest.approx(0.9488453160, abs=1e-8)
    assert test.p_value == pytest.approx(0.0499535562, abs=1e-8)
    assert not test.normal


@pytest.mark.parametrize("n", [8, 50, 300])
def test_royston_normal_scores_agree_with_scipys_shapiro_p_values(n):
    # scipy's Shapiro-Wilk p-value uses Royston's (1992) approximations, the
    # same polynomials: the z-score of each W must be the one behind its p
    rng = np.random.default_rng(n)
    x = rng.normal(size=(n, 3)) * [1.0, 5.0, 0.2]
    test = stats.royston(x)
    z_scipy = [scipy_stats.norm.isf(scipy_stats.shapiro(column).pvalue) for column in x.T]
    np.testing.assert_allclose(test.details["z"], z_scipy, rtol=1e-4, atol=1e-4)
    # independent variables keep about p equivalent degrees of freedom
    assert test.details["edf"] == pytest.approx(3.0, abs=0.1)


def test_royston_one_variable_is_shapiro_wilk_made_chi_square(setosa):
    x = setosa[:, :1]
    test = stats.royston(x)
    p_scipy = scipy_stats.shapiro(x[:, 0]).pvalue
    # H = R = Φ^-1(p/2)², χ² with one degree of freedom: its tail is p again
    assert test.details["edf"] == pytest.approx(1.0)
    assert test.p_value == pytest.approx(p_scipy, rel=1e-3)


@pytest.mark.parametrize("name", ["mardia_skewness", "mardia_kurtosis", "royston", "henze_zirkler"])
def test_each_test_accepts_a_normal_sample_and_rejects_a_bimodal_one(name):
    rng = np.random.default_rng(7)
    cov = [[4.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 1.0]]
    normal = rng.multivariate_normal([10.0, -3.0, 0.0], cov, size=200)
    # two clusters 8 sd apart along one axis: clearly not normal
    bimodal = rng.normal(size=(200, 3))
    bimodal[:100, 0] += 8.0
    if name == "mardia_skewness":
        # two equal clusters are symmetric: skewness cannot see them, a
        # skewed sample it must
        bimodal = np.column_stack([rng.exponential(size=200), rng.normal(size=(200, 2))])
    assert stats.normality_tests(normal)[name].normal
    assert not stats.normality_tests(bimodal)[name].normal


def test_mahalanobis_on_a_known_covariance():
    cov = np.array([[4.0, 0.0, 0.0], [0.0, 9.0, 0.0], [0.0, 0.0, 1.0]])
    x = np.array([[2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [2.0, 3.0, 1.0]])
    np.testing.assert_allclose(stats.mahalanobis(x, np.zeros(3), cov), [1.0, 1.0, np.sqrt(3.0)])
    # a rotated covariance: the distance is invariant under the rotation
    angle = 0.7
    rot = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    np.testing.assert_allclose(
        stats.mahalanobis(x @ rot.T, np.zeros(3), rot @ cov @ rot.T), [1.0, 1.0, np.sqrt(3.0)]
    )


def test_sigma_bounds_hold_the_one_dimensional_shares():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(200_000, 3))
    d = stats.mahalanobis(x, np.zeros(3), np.eye(3))
    shares = [(d <= bound).mean() for bound in stats.sigma_bounds(3)]
    np.testing.assert_allclose(shares, [0.6827, 0.9545, 0.9973], atol=0.004)
    assert stats.sigma_bounds(1) == pytest.approx([1.0, 2.0, 3.0])


def test_degenerate_samples_get_one_line_errors():
    with pytest.raises(InputError, match="singular covariance"):
        stats.mardia(np.ones((10, 3)))
    with pytest.raises(InputError, match="positive definite"):
        stats.mahalanobis(np.ones((2, 2)), np.zeros(2), np.zeros((2, 2)))
    with pytest.raises(InputError, match="n ≥ 4"):
        stats.royston(np.ones((3, 2)))
    with pytest.raises(InputError, match="finite"):
        stats.henze_zirkler(np.full((5, 2), np.nan))
