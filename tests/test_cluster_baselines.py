"""Tests of the segmentation baselines: k-means, LLE, FOREL and Litinskii-Romanov."""

import functools

import numpy as np
import pytest
from scipy.spatial import cKDTree
from sklearn.datasets import load_iris
from sklearn.utils.estimator_checks import parametrize_with_checks

import geomark as gm
from geomark import pipeline
from geomark.cluster import (
    SEGMENTERS,
    SOM1D,
    Forel,
    KMeansSegmenter,
    LitinskiiRomanov,
    LLESegmenter,
    forel_centres,
    kmeans_centres,
    lle_centres,
    lr_centres,
    threshold_sweep,
)
from geomark.errors import InputError
from geomark.shape.hull import prune_nodes

#: Instances for scikit-learn's checks; the thresholds suit its test data
#: (standardised blobs, about unit spread), not the body's normalised units.
CONTRACT_ESTIMATORS = [
    KMeansSegmenter(n_centres=3, random_state=0),
    LLESegmenter(n_centres=3, sample_fraction=1.0, n_neighbors=5, random_state=0),
    Forel(radius=1.0, random_state=0),
    Forel(radius=1.0, centre="mean", random_state=0),
    LitinskiiRomanov(threshold=1.0, random_state=0),
]


def _without_array_api(decorator):
    """``parametrize_with_checks``' parameters, less the array-API check.

    The baselines work on NumPy arrays only; scikit-learn's array-API check
    skips itself unless SCIPY_ARRAY_API is set, and a skip must not pass for
    a test.
    """
    names, params = decorator.args
    kept = [
        p
        for p in params
        if _check_name(p.values[1] if hasattr(p, "values") else p[1]) != "check_array_api_input"
    ]
    return pytest.mark.parametrize(names, kept, **decorator.kwargs)


def _check_name(check):
    return (check.func if isinstance(check, functools.partial) else check).__name__


# Every check passes, so none is marked as an expected failure.
@_without_array_api(parametrize_with_checks(CONTRACT_ESTIMATORS))
def test_sklearn_contract(estimator, check):
    check(estimator)


# --- the thesis' own checks: five compact clusters and IRIS ---------------------------------

#: Five well-separated Gaussian clusters of 50 points, spread 0.5 (Figs. 11-12).
FIVE_CENTRES = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0], [10.0, 10.0], [5.0, 5.0]])


@pytest.fixture(scope="module")
def five_blobs():
    rng = np.random.default_rng(0)
    return np.vstack([rng.normal(c, 0.5, (50, 2)) for c in FIVE_CENTRES])


def _matched(centres, targets):
    """``centres`` reordered to the nearest of ``targets``, one each."""
    order = [int(np.argmin(np.linalg.norm(centres - t, axis=1))) for t in targets]
    assert sorted(order) == list(range(len(targets)))
    return centres[order]


@pytest.mark.parametrize("method", ["lr", "forel"])
def test_five_clusters_on_a_plateau(five_blobs, method):
    # The blobs are ~7 apart (nearest centres) and ~0.5 wide, so any threshold
    # well above a blob's width and below the gaps sees exactly five.
    thresholds = np.arange(2.0, 5.01, 0.25)
    counts = threshold_sweep(five_blobs, thresholds, method=method, rng=0)
    np.testing.assert_array_equal(counts, 5)
    # At the small end every point is its own cluster, at the large one a
    # single cluster holds all.
    ends = threshold_sweep(five_blobs, [0.01, 30.0], method=method, rng=0)
    np.testing.assert_array_equal(ends, [len(five_blobs), 1])


@pytest.mark.parametrize(
    "fit",
    [
        lambda x: lr_centres(x, 3.0)[0],
        lambda x: forel_centres(x, 3.0, rng=0)[0],
        lambda x: forel_centres(x, 3.0, centre="mean", rng=0)[0],
    ],
    ids=["lr", "forel-point", "forel-mean"],
)
def test_five_clusters_centres_near_the_truth(five_blobs, fit):
    # A blob's dense middle (LR's survivor, FOREL's centre of gravity or the
    # point nearest it) lies within ~one spread (0.5) of its true centre.
    np.testing.assert_allclose(_matched(fit(five_blobs), FIVE_CENTRES), FIVE_CENTRES, atol=0.5)


def test_kmeans_finds_the_five_centres(five_blobs):
    centres, labels = kmeans_centres(five_blobs, 5, rng=0)
    centres = _matched(centres, FIVE_CENTRES)
    blob_means = five_blobs.reshape(5, 50, 2).mean(axis=1)
    # Separated blobs: k-means' partition is the blobs, so its centres are the
    # blob means (to rounding) ...
    np.testing.assert_allclose(centres, blob_means, atol=1e-9)
    # ... which lie within 4 standard errors (0.5 / sqrt(50) = 0.07) of the truth.
    np.testing.assert_allclose(centres, FIVE_CENTRES, atol=4 * 0.5 / np.sqrt(50))
    assert len(np.unique(labels.reshape(5, 50), axis=1)) == 5


def _plateaus(thresholds, counts):
    """(count, first threshold, last threshold) of each run of equal counts."""
    runs = []
    for t, k in zip(thresholds, counts):
        if runs and runs[-1][0] == k:
            runs[-1][2] = t
        else:
            runs.append([int(k), t, t])
    return runs


def test_iris_plateaus_three_then_two_then_one():
    # The thesis' Fig. 13 (raw IRIS features, as Litinskii and Romanov used):
    # plateaus of 3 and then 2 clusters as the threshold grows, then 1.
    thresholds = np.round(np.arange(0.5, 4.01, 0.05), 2)
    counts = threshold_sweep(load_iris().data, thresholds, method="lr")
    runs = [r for r in _plateaus(thresholds, counts) if r[2] - r[1] >= 0.3]
    assert [r[0] for r in runs[-3:]] == [3, 2, 1]
    assert counts[-1] == 1
    assert np.all(np.diff(counts[thresholds >= 1.0]) <= 0)  # no more clusters as T grows


# --- the sparse Litinskii-Romanov against the thesis' dense N x N form ----------------------


def _dense_lr(points, threshold):
    """Eqs. 2-4 on the full distance matrix, with the estimator's default rate schedule."""
    d2 = ((points[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)
    w = np.where(d2 <= threshold**2, threshold**2 / (d2 + threshold**2), 0.0)  # eq. 2
    s = w.sum(axis=1)  # eq. 3, w_ii = 1 included
    np.fill_diagonal(w, 0.0)  # w_ii (S_i - S_i) = 0 in eq. 4
    while True:
        alive = s > 0
        live_w = w * alive[:, None] * alive[None, :]
        change = (live_w * (s[:, None] - s[None, :])).sum(axis=1)  # eq. 4
        if not change.any():
            break
        s = np.maximum(s + 0.5 / (1.0 + live_w.sum(axis=1).max()) * change, 0.0)
    # Survivors within T of a stronger one (tied neurons, such as a lone
    # linked pair) merge into it, strongest first, ties to the lower index.
    survivors = np.flatnonzero(s > 0)
    kept = []
    for i in survivors[np.argsort(-s[survivors], kind="stable")]:
        if all(d2[i, j] > threshold**2 for j in kept):
            kept.append(i)
    return np.sort(kept), s


def test_sparse_lr_equals_the_dense_reference():
    rng = np.random.default_rng(7)
    points = np.vstack([rng.normal(c, 0.3, (50, 2)) for c in [(0, 0), (2, 0), (1, 1.5), (3, 2)]])
    points = np.vstack([points, rng.uniform(-1, 4, (40, 2))])
    for threshold in (0.3, 0.8):
        survivors, activity = _dense_lr(points, threshold)
        lr = LitinskiiRomanov(threshold=threshold, max_samples=None).fit(points)
        assert len(survivors) > 1
        order = np.argsort(lr.center_indices_)
        np.testing.assert_array_equal(lr.center_indices_[order], survivors)
        np.testing.assert_allclose(lr.activities_[order], activity[survivors], rtol=1e-9)
        np.testing.assert_array_equal(lr.cluster_centers_, points[lr.center_indices_])


def test_lr_centres_far_apart_and_strongest_first(five_blobs):
    lr = LitinskiiRomanov(threshold=1.5).fit(five_blobs)
    gaps = np.linalg.norm(lr.cluster_centers_[:, None] - lr.cluster_centers_[None], axis=2)
    assert gaps[np.triu_indices(len(gaps), 1)].min() > 1.5
    assert np.all(np.diff(lr.activities_) <= 0)
    np.testing.assert_array_equal(lr.labels_, lr.predict(five_blobs))


def test_lr_tied_duplicates_merge():
    # Two copies of each point: tied neurons never separate, and the merge of
    # survivors within T leaves one centre per cluster.
    points = np.repeat([[0.0, 0.0], [0.1, 0.0], [3.0, 0.0]], 2, axis=0)
    centres, labels = lr_centres(points, 0.5)
    np.testing.assert_array_equal(np.sort(centres[:, 0]), [0.0, 3.0])
    assert labels.tolist() == [labels[0]] * 4 + [labels[4]] * 2


# --- on a body scan --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def body():
    prepared = pipeline.preprocess(gm.read_scan("data_samples/subject_001.ply"), rng=0)
    points2d = pipeline.project(prepared).points2d
    return points2d, pipeline.hull(points2d)


@pytest.mark.parametrize("name", sorted(SEGMENTERS))
def test_every_segmenter_segments_a_body(body, name):
    points2d, outline = body
    seg = pipeline.segment(points2d, SEGMENTERS[name](), outline, rng=0)
    # 22 for the count-driven ones; the threshold-driven defaults were chosen
    # to land in the same range on the sample scans.
    assert 15 <= len(seg.centres) <= 30
    assert seg.centre_keep.mean() >= 0.8
    # the centres span the body, feet to head
    assert seg.centres[:, 0].min() < 0.15 and seg.centres[:, 0].max() > 0.75


def test_forel_centres_are_body_points(body):
    points2d, outline = body
    forel = Forel(random_state=0).fit(points2d)
    centres = forel.cluster_centers_
    assert np.all(cKDTree(points2d).query(centres)[0] == 0)
    assert prune_nodes(centres, outline.polygon).all()
    # each centre is the point of its taxon nearest the taxon's mean
    for k, c in enumerate(centres):
        members = points2d[forel.labels_ == k]
        gaps = np.linalg.norm(members - members.mean(axis=0), axis=1)
        np.testing.assert_array_equal(members[np.argmin(gaps)], c)


def test_kmeans_centres_fall_off_the_body(body):
    # Thesis Fig. 10: k-means knows nothing of the silhouette, and some of its
    # means land in the gaps between the arms and the torso.  On this scan
    # that happens for 13 centres with each of seeds 0-4 (2 off each), and
    # never at 22 (the arms hang well clear of the torso).
    points2d, outline = body
    for seed in range(2):
        centres, _ = kmeans_centres(points2d, 13, rng=seed)
        off = centres[~prune_nodes(centres, outline.polygon)]
        assert len(off) >= 1
        # under the arms: mid-height, beside the torso
        assert np.any((off[:, 0] > 0.4) & (off[:, 0] < 0.7) & (np.abs(off[:, 1]) > 0.1))


@pytest.mark.parametrize("name", ["kmeans", "lle", "lr", "forel"])
def test_deterministic_for_a_seed(body, name):
    points2d = body[0][::10]
    fits = [
        SEGMENTERS[name](random_state=seed).fit(points2d).cluster_centers_
        for seed in (3, np.random.default_rng(3), 4)
    ]
    np.testing.assert_array_equal(fits[0], fits[1])
    assert not np.array_equal(fits[0], fits[2])


def test_lle_centres_are_means_of_the_sample_clusters():
    rng = np.random.default_rng(2)
    t = rng.random(4000)
    points = np.column_stack([t, 0.2 * np.sin(8 * t) + 0.01 * rng.standard_normal(4000)])
    lle = LLESegmenter(n_centres=6, sample_fraction=0.1, max_samples=300, random_state=0)
    lle.fit(points)
    assert len(lle.sample_indices_) == 300  # 10 % is 400, capped at 300
    sample = points[lle.sample_indices_]
    for k, c in enumerate(lle.cluster_centers_):
        np.testing.assert_allclose(c, sample[lle.sample_labels_ == k].mean(axis=0))
    np.testing.assert_array_equal(lle.labels_, lle.predict(points))
    # Along a curve the embedding is 1-D in effect: each cluster is an arc, so
    # the centres step along the curve and cover it.
    assert np.ptp(lle.cluster_centers_[:, 0]) > 0.6
    centres, _ = lle_centres(points, 6, sample_fraction=0.1, max_samples=300, rng=0)
    np.testing.assert_array_equal(centres, lle.cluster_centers_)


def test_registry_contract():
    assert sorted(SEGMENTERS) == ["forel", "kmeans", "lle", "lr", "som"]
    assert isinstance(SEGMENTERS["som"](n_centres=9), SOM1D)
    assert SEGMENTERS["som"](n_centres=9).n_nodes == 9
    assert SEGMENTERS["kmeans"](n_centres=9).n_centres == 9
    assert SEGMENTERS["lle"](n_centres=9, n_neighbors=8).get_params()["n_neighbors"] == 8
    # the threshold-driven ones take n_centres and ignore it
    assert SEGMENTERS["lr"](n_centres=9).get_params() == LitinskiiRomanov().get_params()
    assert SEGMENTERS["forel"](n_centres=9, radius=0.2).radius == 0.2


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: lr_centres([[0.0, 0.0]], -1.0), "expected threshold in (0, inf), got -1.0"),
        (lambda: forel_centres([[0.0, 0.0]], 0.0), "expected radius in (0, inf), got 0.0"),
        (lambda: forel_centres([[0.0, 0.0]], 1.0, centre="x"), "expected centre 'point' or"),
        (lambda: threshold_sweep([[0.0, 0.0]], [1.0], method="x"), "expected method one of"),
        (
            lambda: kmeans_centres([[0.0, 0.0]], 2),
            "expected n_centres <= n_samples, got n_centres=2",
        ),
        (lambda: lr_centres([[0.0, 0.0]], 1.0, max_samples=0), "expected max_samples as a"),
        (
            lambda: lle_centres(np.zeros((20, 2)), 3),
            "expected n_samples > max(n_neighbors, n_centres - 1)",
        ),
        (lambda: lr_centres([[np.nan, 0.0]], 1.0), "expected finite points"),
    ],
)
def test_bad_input_one_line_errors(call, message):
    with pytest.raises(InputError) as info:
        call()
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)
