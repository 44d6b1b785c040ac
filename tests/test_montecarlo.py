"""Monte Carlo over estimates: seeds where the method reads them, bootstrap where not."""

from __future__ import annotations

import numpy as np
import pytest

from geomark import pipeline
from geomark._validation import check_rng
from geomark.errors import InputError
from geomark.estimate import METHODS, MarkerEstimator, estimate_markers, register_method
from geomark.io import Scan
from geomark.markers import MarkerSet
from geomark.montecarlo import monte_carlo
from geomark.synth.procedural import make_body

#: "skeleton" reads the medial axis, not the SOM (seed-blind); "maier2011"
#: places the markers at the SOM's nodes (seed-driven) and estimates the mean
#: of several SOM runs.
BLIND, DRIVEN = {"method": "skeleton"}, {"method": "maier2011"}


@pytest.fixture(scope="module")
def body():
    return make_body(30_000, rng=3)


@pytest.fixture(scope="module")
def blind_runs(body):
    return monte_carlo(body.points, runs=4, rng=0, **BLIND)


def test_a_method_that_ignores_its_seed_is_bootstrapped(blind_runs, body):
    # two seeds give the same markers, so the spread comes from resampling the points
    assert blind_runs.source == "bootstrap"
    assert blind_runs.runs.shape == (4, 13, 3)
    assert (blind_runs.spread > 0).all() and (blind_runs.spread < 40).all()
    assert len(set(blind_runs.seeds.tolist())) == 1
    # the estimate beside the runs is the scan's own, not a resampled one
    alone = estimate_markers(Scan(body.points), rng=int(blind_runs.seeds[0]), **BLIND)
    np.testing.assert_array_equal(blind_runs.estimate.to_array(), alone.to_array())
    assert blind_runs.estimate.flags == alone.flags


def test_seeded_runs_share_the_stages_before_the_segmenter_and_match_whole_estimates(body):
    """The fast path (one preprocessing, hull and skeleton; every segmenter run lifted
    alone) gives the runs of estimating each run from scratch, to 1e-9."""
    scan = Scan(body.points)
    mc = monte_carlo(scan, runs=3, rng=0, **DRIVEN)
    assert mc.source == "seeds" and mc.runs.shape == (3, 13, 3) and mc.spread.max() > 1.0
    seed = int(mc.seeds[0])
    for r in range(3):
        # from scratch: the whole estimator again (preprocessing included), and
        # its last segmenter run - the r-th of every estimate with this seed -
        # lifted on its own
        _, stages = estimate_markers(scan, rng=seed, n_runs=r + 1, return_stages=True, **DRIVEN)
        lifted = pipeline.lift(stages.runs[r].labelling.to_array(), stages.projection, stages.hull)
        whole = stages.prepared.frame.to_input(lifted.points)
        np.testing.assert_allclose(mc.runs[r], whole, rtol=0, atol=1e-9)
    # run 0 is the one-run estimate with that seed
    alone = estimate_markers(scan, rng=seed, n_runs=1, **DRIVEN)
    np.testing.assert_allclose(mc.runs[0], alone.to_array(), rtol=0, atol=1e-9)
    # and the estimate beside the runs is the method's own (its mean of more runs
    # than the three here), flags and all
    own = estimate_markers(scan, rng=seed, **DRIVEN)
    assert METHODS["maier2011"].estimator().n_runs > 3
    np.testing.assert_allclose(mc.estimate.to_array(), own.to_array(), rtol=0, atol=1e-9)
    assert mc.estimate.flags == own.flags and mc.estimate.frame == own.frame


def test_preprocessing_does_not_read_its_seed_on_the_samples():
    """What lets the seeded runs share one preprocessing: other rngs, the same bits."""
    from generic import SAMPLES

    from geomark.io import read_scan

    for path in sorted(SAMPLES.glob("*.ply"))[:2]:
        scan = read_scan(path)
        first, other = (pipeline.preprocess(scan, rng=seed) for seed in (0, 987_654))
        np.testing.assert_array_equal(first.points, other.points)
        assert first.frame.to_dict() == other.frame.to_dict() and first.stature == other.stature


def test_same_rng_same_runs_in_one_or_two_processes(body, blind_runs):
    again = monte_carlo(body.points, runs=4, rng=0, n_jobs=2, **BLIND)
    np.testing.assert_array_equal(again.runs, blind_runs.runs)


def test_means_covariances_and_mahalanobis(blind_runs, body):
    mc = blind_runs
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


class _Centroid(MarkerEstimator):
    """Every marker at the points' centroid, plus ``jitter`` mm of seeded noise:
    an estimator without segmenter runs, estimated whole every run."""

    def __init__(self, *, jitter=0.0, name="centroid", random_state=None):
        self.jitter = jitter
        self.name = name
        self.random_state = random_state

    def fit(self, scan, y=None):
        points = getattr(scan, "points", scan)
        noise = check_rng(self.random_state).normal(size=(13, 3)) * self.jitter
        centre = np.tile(points.mean(axis=0), (13, 1))
        self.markers_ = MarkerSet.from_array(centre + noise, method=self.name)
        return self


@pytest.fixture
def centroid():
    register_method("test-centroid", _Centroid, description="centroid, for tests")
    yield "test-centroid"
    del METHODS["test-centroid"]


def test_an_estimator_without_segmenter_runs_is_estimated_whole(centroid):
    points = np.random.default_rng(1).normal(size=(500, 3)) * 300
    calls = []
    seeded = monte_carlo(points, runs=4, rng=2, method=centroid, jitter=5.0,
                         progress=lambda done, total: calls.append((done, total)))  # fmt: skip
    assert seeded.source == "seeds" and len(set(seeded.seeds.tolist())) == 4
    # two trial runs are kept, the other two follow; the estimate is run 0
    assert calls[0] == (2, 4) and calls[-1] == (4, 4)
    np.testing.assert_array_equal(seeded.estimate.to_array(), seeded.runs[0])
    blind = monte_carlo(points, runs=3, rng=2, method=centroid)
    assert blind.source == "bootstrap" and blind.spread.min() > 0
    np.testing.assert_allclose(blind.estimate.to_array()[0], points.mean(axis=0))


def test_progress_is_reported_to_a_callable_up_to_every_run(body):
    calls = []
    monte_carlo(body.points, runs=3, rng=0, progress=lambda d, t: calls.append((d, t)), **BLIND)
    assert calls == [(1, 3), (2, 3), (3, 3)]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"runs": 1}, "runs"),
        ({"source": "dice"}, "source"),
        ({"n_jobs": 0}, "n_jobs"),
        ({"method": "nope"}, "method"),
        ({"progress": "yes"}, "progress"),
    ],
)
def test_bad_arguments(body, kwargs, message):
    with pytest.raises(InputError, match=message):
        monte_carlo(body.points, **kwargs)
