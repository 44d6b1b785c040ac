"""Monte Carlo over estimates: seeds where the method reads them, bootstrap where not."""

from __future__ import annotations

import numpy as np
import pytest

from geomark.errors import InputError
from geomark.montecarlo import monte_carlo
from geomark.synth.procedural import make_body


@pytest.fixture(scope="module")
def body():
    return make_body(30_000, rng=3)


@pytest.fixture(scope="module")
def default_runs(body):
    return monte_carlo(body.points, runs=4, rng=0)


def test_a_method_that_ignores_its_seed_is_bootstrapped(default_runs):
    # geomark's default rules read the medial axis, not the SOM: two seeds
    # give the same markers, so the spread comes from resampling the points
    assert default_runs.source == "bootstrap"
    assert default_runs.runs.shape == (4, 13, 3)
    assert (default_runs.spread > 0).all() and (default_runs.spread < 40).all()
    assert len(set(default_runs.seeds.tolist())) == 1


def test_the_thesis_rules_read_the_som_so_seeds_spread_them(body):
    mc = monte_carlo(body.points, runs=3, rng=0, method="maier2011-thesis")
    assert mc.source == "seeds" and len(set(mc.seeds.tolist())) == 3
    assert mc.spread.max() > 0


def test_same_rng_same_runs_in_one_or_two_processes(body, default_runs):
    again = monte_carlo(body.points, runs=4, rng=0, n_jobs=2)
    np.testing.assert_array_equal(again.runs, default_runs.runs)


def test_means_covariances_and_mahalanobis(default_runs, body):
    mc = default_runs
    np.testing.assert_allclose(mc.mean, mc.runs.mean(axis=0))
    np.testing.assert_allclose(mc.covariance[0], np.cov(mc.runs[:, 0].T))
    to_mean = mc.mahalanobis_to_mean()
    assert to_mean.shape == (4, 13) and np.isfinite(to_mean).all()
    # r runs in p = 3 dimensions: the squared distances to their own mean
    # (with the ddof-1 covariance) always sum to (r - 1) p
    np.testing.assert_allclose((to_mean**2).sum(axis=0), (4 - 1) * 3)
    to_truth = mc.mahalanobis_to(body.truth)
    assert to_truth.shape == (4, 13) and (to_truth >= 0).all()
    assert mc.mean_markers(method="monte-carlo").method == "monte-carlo"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [({"runs": 1}, "runs"), ({"source": "dice"}, "source"), ({"n_jobs": 0}, "n_jobs")],
)
def test_bad_arguments(body, kwargs, message):
    with pytest.raises(InputError, match=message):
        monte_carlo(body.points, **kwargs)
