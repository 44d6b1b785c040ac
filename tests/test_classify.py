"""Gender classification: LDA by hand (thesis eqs. 25-31), the four cases, the ANSUR ceiling."""

from __future__ import annotations

import numpy as np
import pytest

from geomark import classify
from geomark.errors import InputError


def _two_genders(n=200, shift=1.5, seed=0):
    """Features of two overlapping Gaussian classes, about 85 % separable."""
    rng = np.random.default_rng(seed)
    male = np.arange(n) % 2 == 0
    features = rng.normal(size=(n, 4)) + np.outer(male, [shift, 0.5 * shift, 0.0, 0.0])
    return features, male


def test_lda_is_the_thesis_discriminant_computed_by_hand():
    # a tiny set: the priors, class means and pooled covariance of eqs.
    # 29-31, and the discriminant of eq. 25, written out here
    x = np.array(
        [[1.0, 2.0], [2.0, 3.0], [3.0, 3.0], [6.0, 5.0], [7.0, 8.0], [8.0, 6.0], [6.5, 7.0]]
    )
    male = np.array([False, False, False, True, True, True, True])
    n, k = len(x), 2
    priors = [np.mean(~male), np.mean(male)]  # eq. 29
    means = [x[~male].mean(axis=0), x[male].mean(axis=0)]  # eq. 30
    scatter = sum((x[g] - m).T @ (x[g] - m) for g, m in ((~male, means[0]), (male, means[1])))
    probes = np.array([[4.0, 4.0], [5.0, 4.5], [4.5, 5.5], [2.0, 6.0], [7.0, 2.0]])

    def discriminants(divisor):  # eq. 25 with the pooled covariance scatter / divisor
        sigma_inv = np.linalg.inv(scatter / divisor)
        return np.stack(
            [probes @ sigma_inv @ m - 0.5 * m @ sigma_inv @ m + np.log(p)
             for m, p in zip(means, priors)],
            axis=1,
        )  # fmt: skip

    model = classify.make_classifier("lda").fit(x, male)
    # eq. 31 divides by N - K; the classes are decided the same way (eq. 26)
    np.testing.assert_array_equal(model.predict(probes), discriminants(n - k).argmax(axis=1) == 1)
    # scikit-learn divides the pooled scatter by N: its two-class decision
    # function is delta_male - delta_female with that covariance
    delta = discriminants(n)
    np.testing.assert_allclose(model.decision_function(probes), delta[:, 1] - delta[:, 0])


@pytest.mark.parametrize("name", classify.CLASSIFIERS)
def test_every_classifier_separates_separable_classes(name):
    features, male = _two_genders(shift=6.0)
    result = classify.cross_validated(features, male, classifier=name, cv=5, rng=0)
    assert result["resubstitution"] > 0.97 and result["kfold"] > 0.97
    confusion = np.array(result["kfold_confusion"])
    assert confusion.sum() == len(male) and np.trace(confusion) / len(male) == result["kfold"]


def test_cross_validation_is_honest_on_labels_that_carry_nothing():
    rng = np.random.default_rng(1)
    features = rng.normal(size=(300, 12))
    male = rng.permutation(np.arange(300) % 2 == 0)
    result = classify.cross_validated(features, male, cv=10, rng=0)
    assert 0.35 < result["kfold"] < 0.65
    # resubstitution flatters: it is at least as high as the k-fold estimate
    assert result["resubstitution"] >= result["kfold"] - 0.05


def test_same_seed_same_folds_same_accuracy():
    features, male = _two_genders()
    a = classify.cross_validated(features, male, rng=3)
    b = classify.cross_validated(features, male, rng=3)
    assert a == b


def test_case_two_equals_case_one_when_estimates_are_the_truth():
    truth, male = _two_genders()
    rows = classify.thesis_cases(truth, truth.copy(), male, rng=0)
    by_case = {row["case"]: row for row in rows}
    # the same folds and models, tested on identical rows
    assert by_case["II"]["test"] == by_case["I"]["kfold"]
    assert by_case["estimates"]["kfold"] == by_case["I"]["kfold"]


def test_biased_estimates_fail_case_two_but_separate_among_themselves():
    # every estimate reads the first two lengths 3 sd too long: a model
    # trained on truth calls nearly everyone male, while a model trained on
    # the biased estimates alone separates them as well as truth does
    truth, male = _two_genders()
    estimates = truth + [3.0, 3.0, 0.0, 0.0]
    by_case = {row["case"]: row for row in classify.thesis_cases(truth, estimates, male, rng=0)}
    assert by_case["II"]["test"] < 0.65
    assert by_case["estimates"]["kfold"] > by_case["I"]["kfold"] - 0.05
    confusion = np.array(by_case["II"]["test_confusion"])
    assert confusion[0, 1] > confusion[0, 0]  # women taken for men


def test_cases_per_site_and_with_monte_carlo_means():
    truth, male = _two_genders(n=240)
    sites = np.array(["north_america", "italy", "netherlands"] * 80)
    rows = classify.thesis_cases(truth, truth + 0.1, male, means=truth + 0.05, sites=sites, cv=5)
    keys = {(row["case"], row["site"]) for row in rows}
    assert keys == {
        (case, site)
        for case in ("I", "II", "III", "IV", "estimates")
        for site in ("all", "north_america", "italy", "netherlands")
    }
    assert all(row["n"] == 80 for row in rows if row["site"] != "all")


def test_qda_leaves_out_a_site_with_too_few_of_one_gender_for_a_covariance_each():
    truth, male = _two_genders(n=240)
    # site "b": 5 women, so a 5-fold training fold holds 4 of them, no more
    # than the 4 features (LDA, one pooled covariance, still fits)
    b = np.zeros(len(male), dtype=bool)
    b[np.flatnonzero(~male)[:5]] = True
    b[np.flatnonzero(male)[:40]] = True
    sites = np.where(b, "b", "a")
    lda = {row["site"] for row in classify.thesis_cases(truth, truth, male, sites=sites, cv=5)}
    qda = classify.thesis_cases(truth, truth, male, sites=sites, cv=5, classifier="qda")
    assert lda == {"all", "a", "b"} and {row["site"] for row in qda} == {"all", "a"}


def test_ansur_ceiling_is_what_real_adults_give():
    # 12-feature LDA on all 6,068 ANSUR II adults: 96.7 % (the figure)
    result = classify.ansur_ceiling(cv=10, rng=0)
    assert result["n"] == 6068
    assert result["kfold"] == pytest.approx(0.967, abs=0.006)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda f, m: classify.cross_validated(f, m.astype(int)), "boolean"),
        (lambda f, m: classify.cross_validated(np.full_like(f, np.nan), m), "finite"),
        (lambda f, m: classify.cross_validated(f, m, cv=500), "cv folds"),
        (lambda f, m: classify.cross_validated(f[:10], m), "labels"),
        (lambda f, m: classify.make_classifier("forest"), "classifier"),
        (lambda f, m: classify.thesis_cases(f, f[:, :3], m), "shaped like"),
    ],
)
def test_bad_input_gets_one_line_errors(call, message):
    features, male = _two_genders()
    with pytest.raises(InputError, match=message):
        call(features, male)
