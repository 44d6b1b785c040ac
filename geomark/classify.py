"""Gender classification from segment-length features (thesis §2.5, §4.5).

Functions dealing with (k, 12) feature rows (:func:`geomark.segment_features`)
and a boolean ``male`` label per row. The thesis classifies with linear
discriminant analysis (its eqs. 24–31) and reports resubstitution and
10-fold cross-validated accuracy for four cases:

- **I**: trained and tested on truth markers;
- **II**: trained on truth, tested on estimated markers;
- **III**: trained and tested on Monte-Carlo mean markers;
- **IV**: trained on Monte-Carlo means, tested on single estimates.

Cases II and IV train on one kind of marker and test on another. Here they
are cross-fitted: the subjects are split into the same stratified folds as
the cross-validation, and each fold's estimates are classified by a model
trained on the other folds' truth (or means), so no subject is ever in both
the training and the test set. Case II is then the test of marker quality:
a model fitted to estimates alone can score high even when the estimates
are biased, because a bias that follows body shape still separates the
genders — see :func:`thesis_cases`.

The classifiers are scikit-learn's; beyond the thesis' LDA, QDA, logistic
regression, a linear SVM and gradient boosting run under the same protocol.
"""

from __future__ import annotations

import numpy as np
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis, QuadraticDiscriminantAnalysis
from sklearn.ensemble import GradientBoostingClassifier
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import StratifiedKFold
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import LinearSVC

from ._validation import check_rng
from .errors import InputError

#: Classifier names of :func:`make_classifier`, the thesis' LDA first.
CLASSIFIERS = ("lda", "qda", "logistic", "linear_svm", "gradient_boosting")

#: LDA gender accuracy on CAESAR in the thesis (Tables 10–13), for reports.
THESIS_ACCURACY = {
    "I": {"resubstitution": 0.887, "kfold": 0.8857},
    "II": {"test": 0.608},
    "III": {"resubstitution": 0.771, "kfold": 0.772},
    "IV": {"test": 0.743},
}


def make_classifier(name, *, rng=0):
    """A fresh, unfitted scikit-learn classifier by name.

    Parameters
    ----------
    name : str
        One of :data:`CLASSIFIERS`.
    rng : int or numpy.random.Generator
        Seed of the classifiers that draw random numbers.

    Examples
    --------
    >>> type(make_classifier("lda")).__name__
    'LinearDiscriminantAnalysis'
    """
    seed = int(check_rng(rng).integers(2**31 - 1))
    scaled = lambda model: make_pipeline(StandardScaler(), model)  # noqa: E731
    factories = {
        # the thesis' classifier: no scaling needed (LDA is affine invariant)
        "lda": LinearDiscriminantAnalysis,
        # a little shrinkage of each class covariance keeps QDA defined when
        # two features are nearly collinear (left and right lengths)
        "qda": lambda: QuadraticDiscriminantAnalysis(reg_param=0.01),
        "logistic": lambda: scaled(LogisticRegression(max_iter=2000)),
        "linear_svm": lambda: scaled(LinearSVC(random_state=seed, max_iter=20_000)),
        "gradient_boosting": lambda: GradientBoostingClassifier(random_state=seed),
    }
    if name not in factories:
        raise InputError(f"expected a classifier from {CLASSIFIERS}, got {name!r}")
    return factories[name]()


def cross_validated(features, male, *, classifier="lda", cv=10, rng=0, test_features=None):
    """Resubstitution and stratified k-fold accuracy, with confusion matrices.

    Parameters
    ----------
    features : (k, f) float
        Training rows (e.g. truth-marker features).
    male : (k,) bool
    classifier : str
        See :func:`make_classifier`.
    cv : int
        Folds of the stratified cross-validation (thesis: 10).
    rng : int or numpy.random.Generator
        Seed of the fold split and of random classifiers.
    test_features : (k, f) float, optional
        Other rows of the same subjects (e.g. estimated-marker features):
        each fold's model, trained on ``features`` of the other folds, is
        also scored on this fold's ``test_features`` (cases II and IV).

    Returns
    -------
    dict
        ``resubstitution`` and ``kfold`` accuracies, ``kfold_confusion``
        (2 × 2, rows true female/male, columns predicted), and with
        ``test_features`` also ``test`` and ``test_confusion``.
    """
    features, male = _check(features, male)
    if test_features is not None:
        test_features, _ = _check(test_features, male)
        if test_features.shape != features.shape:
            raise InputError(
                f"expected test features shaped like the training ones {features.shape}, "
                f"got {test_features.shape}"
            )
    rng = check_rng(rng)
    folds = _folds(male, cv, rng)
    seed = int(rng.integers(2**31 - 1))
    model = make_classifier(classifier, rng=seed).fit(features, male)
    result = {"resubstitution": float(model.score(features, male))}
    predicted = np.zeros_like(male)
    predicted_test = np.zeros_like(male)
    for train, test in folds.split(features, male):
        model = make_classifier(classifier, rng=seed).fit(features[train], male[train])
        predicted[test] = model.predict(features[test])
        if test_features is not None:
            predicted_test[test] = model.predict(test_features[test])
    result["kfold"] = float((predicted == male).mean())
    result["kfold_confusion"] = _confusion(male, predicted)
    if test_features is not None:
        result["test"] = float((predicted_test == male).mean())
        result["test_confusion"] = _confusion(male, predicted_test)
    return result


def thesis_cases(truth, estimates, male, *, means=None, sites=None, classifier="lda", cv=10, rng=0):
    """The thesis' classification cases I–IV, for the whole set and per site.

    Parameters
    ----------
    truth : (k, f) float
        Features of the truth markers.
    estimates : (k, f) float
        Features of one estimate per subject (same subjects, same order).
    male : (k,) bool
    means : (k, f) float, optional
        Features of each subject's Monte-Carlo mean markers (cases III, IV).
    sites : (k,) str, optional
        A site per subject; each site is then also classified on its own.
    classifier, cv, rng
        See :func:`cross_validated`.

    Returns
    -------
    list of dict
        One row per (case, site): ``case`` ("I", "II", "III", "IV" or
        "estimates"), ``site`` ("all" or a site name; a site too small for
        ``cv`` folds that each train on more subjects than features is left
        out), ``n`` and the accuracies of :func:`cross_validated` (``test``
        for II and IV).
        The "estimates" case is trained and tested on the estimates alone:
        it measures how separable biased estimates are, not how good they
        are, and can exceed case I.
    """
    truth, male = _check(truth, male)
    estimates, _ = _check(estimates, male)
    groups = [("all", np.ones(len(male), dtype=bool))]
    if sites is not None:
        sites = np.asarray(sites)
        if sites.shape != male.shape:
            raise InputError(f"expected one site per subject ({len(male)}), got {sites.shape}")
        # a site is classified on its own only where every training fold
        # still has more subjects than features (else LDA is undefined; QDA
        # needs that of each gender)
        groups += [
            (str(site), sites == site)
            for site in np.unique(sites)
            if _enough(male[sites == site], truth.shape[1], cv, per_class=classifier == "qda")
        ]
    if not _enough(male, truth.shape[1], cv, per_class=classifier == "qda"):
        raise InputError(
            f"expected more subjects per training fold than the {truth.shape[1]} features, got "
            f"{len(male)} subjects in {cv} folds"
        )
    means = None if means is None else _check(means, male)[0]
    rows = []
    for site, keep in groups:
        options = {"classifier": classifier, "cv": cv, "rng": rng}
        # one cross-validation trains on truth (or means) and scores both
        # the held-out truth (case I, III) and the held-out estimates (II, IV)
        cases = _train_and_test(truth[keep], estimates[keep], male[keep], "I", "II", options)
        cases["estimates"] = cross_validated(estimates[keep], male[keep], **options)
        if means is not None:
            cases |= _train_and_test(means[keep], estimates[keep], male[keep], "III", "IV", options)
        for case in ("I", "II", "III", "IV", "estimates"):
            if case in cases:
                rows.append({"case": case, "site": site, "n": int(keep.sum())} | cases[case])
    return rows


def lda_accuracy(features, male, *, cv=10, rng=0):
    """Gender classification accuracy of LDA on 12-feature rows.

    Parameters
    ----------
    features : (n, 12) float
    male : (n,) bool
    cv : int or None
        Folds of stratified cross-validation; ``None`` for resubstitution
        (train and test on all rows, which the thesis also reports).
    rng : int or numpy.random.Generator
        Shuffles the folds.

    Returns
    -------
    float
        Fraction correct.

    Notes
    -----
    Columns that are exact copies of an earlier one (the ANSUR protocol's
    left = right) are dropped first: LDA's decision is the same and no
    collinearity warning is raised.
    """
    features = np.asarray(features, dtype=np.float64)
    male = np.asarray(male, dtype=bool)
    if features.ndim != 2 or len(features) != len(male):
        raise InputError(
            f"expected (n, k) features and n labels, got {features.shape} and {male.shape}"
        )
    keep = [
        j
        for j in range(features.shape[1])
        if not any(np.array_equal(features[:, j], features[:, i]) for i in range(j))
    ]
    result = cross_validated(features[:, keep], male, cv=cv or 10, rng=rng)
    return result["resubstitution" if cv is None else "kfold"]


def ansur_ceiling(*, classifier="lda", cv=10, rng=0, ansur=None):
    """The same protocol on real people: the 12 features measured in ANSUR II.

    ANSUR II has no joint centres; :mod:`geomark.ansur` maps each feature to
    the measurement spanning the same segment (its module docstring gives
    the mapping). Left and right features share one measurement there, so
    the model sees the 8 distinct columns.

    Returns
    -------
    dict
        As :func:`cross_validated`, plus ``n``.
    """
    from .ansur import load_ansur

    ansur = ansur if ansur is not None else load_ansur()
    features = ansur.protocol_features(distinct=True)
    result = cross_validated(features, ansur.male, classifier=classifier, cv=cv, rng=rng)
    return result | {"n": len(ansur)}


def _train_and_test(train, test, male, train_case, test_case, options):
    result = cross_validated(train, male, test_features=test, **options)
    tested = {key: result.pop(key) for key in ("test", "test_confusion")}
    return {train_case: result, test_case: tested}


def _enough(male, n_features, cv, *, per_class=False):
    """Whether every training fold has more subjects than features (for QDA,
    which fits a covariance per class, more of each gender)."""
    smaller = int(min(male.sum(), (~male).sum()))
    if per_class:
        return smaller >= cv and smaller - -(-smaller // cv) > n_features
    return smaller >= cv and len(male) - -(-len(male) // cv) > n_features


def _check(features, male):
    features = np.asarray(features, dtype=np.float64)
    male = np.asarray(male)
    if features.ndim != 2 or len(features) != len(male):
        raise InputError(
            f"expected (k, f) features and k labels, got shapes {features.shape} and {male.shape}"
        )
    if male.dtype != bool:
        raise InputError(f"expected boolean 'male' labels, got dtype {male.dtype}")
    if not np.isfinite(features).all():
        bad = int((~np.isfinite(features)).any(axis=1).sum())
        raise InputError(f"expected finite features, got {bad} rows with NaN or inf")
    return features, male


def _folds(male, cv, rng):
    smaller = int(min(male.sum(), (~male).sum()))
    if not isinstance(cv, (int, np.integer)) or cv < 2 or cv > smaller:
        raise InputError(
            f"expected cv folds between 2 and the smaller class size ({smaller}), got {cv!r}"
        )
    return StratifiedKFold(n_splits=int(cv), shuffle=True, random_state=int(rng.integers(2**31)))


def _confusion(male, predicted):
    return confusion_matrix(male, predicted, labels=[False, True]).tolist()
