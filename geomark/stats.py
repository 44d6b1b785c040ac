"""Multivariate statistics of marker distributions (thesis §4.4).

Functions dealing with (n, p) samples — typically the n Monte-Carlo runs of
one marker (p = 3) or of a set of markers: Mahalanobis distances with their
σ bounds (thesis eq. 49, Figs. 56–57) and three tests of multivariate
normality the thesis applies before it trusts those distances: Mardia's
skewness and kurtosis (eqs. 40–43), Royston's H (eqs. 44–46) and
Henze–Zirkler's T (eqs. 47–48).

Each test returns a :class:`NormalityTest` whose ``normal`` says whether
multivariate normality survives at the given significance level.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy import stats as _stats

from .errors import InputError


@dataclasses.dataclass(frozen=True)
class NormalityTest:
    """The outcome of a test of multivariate normality.

    Attributes
    ----------
    name : str
        ``"mardia_skewness"``, ``"mardia_kurtosis"``, ``"royston"`` or
        ``"henze_zirkler"``.
    statistic : float
        The test's statistic (Mardia: the χ² or z statistic, not b1,p / b2,p,
        which are in ``details``).
    p_value : float
    normal : bool
        ``p_value > alpha``: normality is not rejected.
    details : dict
        Intermediate values (e.g. ``b1p``, ``b2p``, degrees of freedom).
    """

    name: str
    statistic: float
    p_value: float
    normal: bool
    details: dict = dataclasses.field(default_factory=dict)


def mahalanobis(x, mean, cov):
    """Mahalanobis distance of each row of ``x`` to ``mean`` (thesis eq. 49).

    Parameters
    ----------
    x : (n, p) float or (p,) float
    mean : (p,) float
    cov : (p, p) float
        Symmetric positive definite.

    Returns
    -------
    (n,) float
        ``sqrt((x - mean)^T cov^-1 (x - mean))`` per row.

    Raises
    ------
    InputError
        Shapes that do not match, or a covariance that is not positive
        definite (a spread of zero along some direction has no Mahalanobis
        distance).

    Examples
    --------
    >>> float(mahalanobis([[2.0, 0.0]], [0.0, 0.0], [[4.0, 0.0], [0.0, 1.0]])[0])
    1.0
    """
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    mean = np.asarray(mean, dtype=np.float64)
    cov = np.asarray(cov, dtype=np.float64)
    p = x.shape[1]
    if mean.shape != (p,) or cov.shape != (p, p):
        raise InputError(
            f"expected a ({p},) mean and a ({p}, {p}) covariance for {p}-variate points, "
            f"got {mean.shape} and {cov.shape}"
        )
    try:
        factor = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        raise InputError(
            "expected a positive definite covariance, got a singular one "
            f"(eigenvalues {np.round(np.linalg.eigvalsh(cov), 6).tolist()})"
        ) from None
    z = np.linalg.solve(factor, (x - mean).T)
    return np.sqrt((z**2).sum(axis=0))


def sigma_bounds(p, *, k=(1, 2, 3)):
    """Mahalanobis radii that hold what ±kσ holds in one dimension.

    A 1-D normal puts 68.3 %, 95.4 % and 99.7 % of its mass within 1, 2 and
    3 σ; the p-variate ellipsoids holding the same shares have the radii
    ``sqrt(chi2.ppf(share, p))`` — the vertical lines of thesis Figs. 56–57.

    Examples
    --------
    >>> np.round(sigma_bounds(1), 6).tolist()
    [1.0, 2.0, 3.0]
    """
    shares = _stats.chi2.cdf(np.asarray(k, dtype=np.float64) ** 2, 1)
    return np.sqrt(_stats.chi2.ppf(shares, p))


def mardia(x, *, alpha=0.05):
    """Mardia's tests of multivariate skewness and kurtosis (thesis eqs. 40–43).

    Skewness: ``b1,p = (1/n²) Σ_ij (d_ij)³`` with ``d_ij = (x_i − x̄)^T S^-1
    (x_j − x̄)`` and S the covariance with divisor n; ``n b1,p / 6`` is
    asymptotically χ² with p(p+1)(p+2)/6 degrees of freedom (with the
    small-sample correction factor when n < 20). Kurtosis: ``b2,p = (1/n)
    Σ_i d_ii²``, asymptotically normal with mean p(p+2) and variance
    8p(p+2)/n.

    Parameters
    ----------
    x : (n, p) float
    alpha : float
        Significance level.

    Returns
    -------
    skewness, kurtosis : NormalityTest
    """
    x = _sample(x, min_rows=3)
    n, p = x.shape
    d = _centred_products(x, ddof=0)
    b1p = float((d**3).sum() / n**2)
    b2p = float((np.diag(d) ** 2).sum() / n)
    df = p * (p + 1) * (p + 2) / 6
    skew = n * b1p / 6
    if n < 20:
        skew *= (p + 1) * (n + 1) * (n + 3) / (n * ((n + 1) * (p + 1) - 6))
    p_skew = float(_stats.chi2.sf(skew, df))
    kurt = (b2p - p * (p + 2)) * np.sqrt(n / (8 * p * (p + 2)))
    p_kurt = float(2 * _stats.norm.sf(abs(kurt)))
    return (
        NormalityTest(
            "mardia_skewness", float(skew), p_skew, p_skew > alpha, {"b1p": b1p, "df": df}
        ),
        NormalityTest("mardia_kurtosis", float(kurt), p_kurt, p_kurt > alpha, {"b2p": b2p}),
    )


def royston(x, *, alpha=0.05):
    """Royston's H test (thesis eqs. 44–46).

    Each variable's Shapiro–Wilk W is turned into a normal score with
    Royston's (1992) polynomial approximations; their squared transforms R_j
    are summed into H = e Σ R_j / p, χ² with e equivalent degrees of freedom,
    where e shrinks from p towards 1 as the variables correlate
    (Royston 1983).

    Parameters
    ----------
    x : (n, p) float
        4 ≤ n ≤ 2000 (the range of the approximations).
    alpha : float

    Returns
    -------
    NormalityTest
    """
    x = _sample(x, min_rows=4)
    n, p = x.shape
    if n > 2000:
        raise InputError(f"expected at most 2000 samples for Royston's test, got {n}")
    w = np.array([_stats.shapiro(column).statistic for column in x.T])
    if n <= 11:
        g = -2.273 + 0.459 * n
        m = 0.5440 - 0.39978 * n + 0.025054 * n**2 - 0.0006714 * n**3
        s = np.exp(1.3822 - 0.77857 * n + 0.062767 * n**2 - 0.0020322 * n**3)
        z = (-np.log(g - np.log1p(-w)) - m) / s
    else:
        u = np.log(n)
        m = -1.5861 - 0.31082 * u - 0.083751 * u**2 + 0.0038915 * u**3
        s = np.exp(-0.4803 - 0.082676 * u + 0.0030302 * u**2)
        z = (np.log1p(-w) - m) / s
    r = _stats.norm.ppf(_stats.norm.cdf(-z) / 2) ** 2
    corr = np.corrcoef(x, rowvar=False).reshape(p, p)
    nu = 0.21364 + 0.015124 * np.log(n) ** 2 - 0.0018034 * np.log(n) ** 3
    c = corr**5 * (1 - 0.715 * (1 - corr) ** 0.715 / nu)
    mean_c = (c.sum() - p) / (p * p - p) if p > 1 else 0.0
    edf = p / (1 + (p - 1) * mean_c)
    h = float(edf * r.sum() / p)
    p_value = float(_stats.chi2.sf(h, edf))
    return NormalityTest(
        "royston", h, p_value, p_value > alpha, {"w": w.tolist(), "z": z.tolist(), "edf": edf}
    )


def henze_zirkler(x, *, alpha=0.05):
    """Henze–Zirkler's test (thesis eqs. 47–48).

    T compares the empirical characteristic function of the standardised
    sample with the normal one, weighted by a Gaussian of smoothing β (the
    optimal choice of Henze & Zirkler, 1990); its p-value comes from the
    log-normal with the statistic's mean and variance under normality.
    ``x`` is an (n, p) sample, n ≥ 3; ``alpha`` and the result as for
    :func:`royston`.
    """
    x = _sample(x, min_rows=3)
    n, p = x.shape
    d = _centred_products(x, ddof=0)
    diag = np.diag(d)
    # ||Y_j − Y_k||² = d_jj + d_kk − 2 d_jk
    pair = diag[:, None] + diag[None, :] - 2 * d
    b = (((2 * p + 1) / 4) ** (1 / (p + 4)) * n ** (1 / (p + 4))) / np.sqrt(2)
    b2 = b * b
    t = (
        np.exp(-b2 / 2 * pair).sum() / n
        - 2 * (1 + b2) ** (-p / 2) * np.exp(-b2 / (2 * (1 + b2)) * diag).sum()
        + n * (1 + 2 * b2) ** (-p / 2)
    )
    a = 1 + 2 * b2
    mu = 1 - a ** (-p / 2) * (1 + p * b2 / a + p * (p + 2) * b2**2 / (2 * a**2))
    w = (1 + b2) * (1 + 3 * b2)
    var = (
        2 * (1 + 4 * b2) ** (-p / 2)
        + 2 * a ** (-p) * (1 + 2 * p * b2**2 / a**2 + 3 * p * (p + 2) * b2**4 / (4 * a**4))
        - 4 * w ** (-p / 2) * (1 + 3 * p * b2**2 / (2 * w) + p * (p + 2) * b2**4 / (2 * w**2))
    )
    log_mean = np.log(mu**4 / (var + mu**2)) / 2
    log_sd = np.sqrt(np.log((var + mu**2) / mu**2))
    p_value = float(_stats.lognorm.sf(t, s=log_sd, scale=np.exp(log_mean)))
    return NormalityTest("henze_zirkler", float(t), p_value, p_value > alpha, {"beta": float(b)})


def normality_tests(x, *, alpha=0.05):
    """All four tests of :func:`mardia`, :func:`royston` and :func:`henze_zirkler`.

    Returns
    -------
    dict of str to NormalityTest
    """
    skew, kurt = mardia(x, alpha=alpha)
    tests = (skew, kurt, royston(x, alpha=alpha), henze_zirkler(x, alpha=alpha))
    return {test.name: test for test in tests}


def _sample(x, *, min_rows):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or len(x) < min_rows or x.shape[1] < 1:
        raise InputError(f"expected an (n, p) sample with n ≥ {min_rows}, got shape {np.shape(x)}")
    if not np.isfinite(x).all():
        raise InputError("expected finite samples, got NaN or inf")
    return x


def _centred_products(x, *, ddof):
    """(n, n) ``(x_i − x̄)^T S^-1 (x_j − x̄)``, S the covariance with divisor n − ddof."""
    centred = x - x.mean(axis=0)
    cov = centred.T @ centred / (len(x) - ddof)
    try:
        return centred @ np.linalg.solve(cov, centred.T)
    except np.linalg.LinAlgError:
        raise InputError(
            "expected samples that spread in every direction, got a singular covariance "
            "(identical runs, or fewer samples than variables?)"
        ) from None
