"""Monte Carlo over marker estimates (thesis §4.2): spread, means, covariances.

The thesis ran its estimator ten times per subject, each run with a new
seed of its only random stage (the SOM), and studied the distribution of
the markers: means, covariances, normality, Mahalanobis distances
(:mod:`geomark.stats`). A run here differs by the seed of the method's
random stage: for the estimators of :mod:`geomark.estimate`, its segmenter,
rerun on one preprocessing, projection, hull and skeleton (none of which
reads the seed). A method whose markers do not depend on its seed (rules
that read the medial axis, not the SOM) would show a spread of exactly zero
that way; it gets its spread from resampling the scan's points instead (a
bootstrap: the same number of points drawn with replacement), and the
result says which of the two it was.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._parallel import map_in_processes, progress_callback
from ._validation import check_rng
from .errors import InputError
from .markers import MARKER_NAMES, MarkerSet
from .stats import mahalanobis

#: How a Monte-Carlo run differs from the others.
SOURCES = ("auto", "seeds", "bootstrap")


@dataclasses.dataclass(frozen=True)
class MonteCarlo:
    """The runs of one subject's Monte Carlo and their distribution.

    Attributes
    ----------
    runs : (r, 13, 3) float
        Each run's markers, in the scan's frame and units.
    units : str
    source : str
        ``"seeds"`` (every random stage reseeded) or ``"bootstrap"`` (the
        scan's points resampled, for methods whose markers ignore the seed).
    seeds : (r,) int
        The estimator seed of each run (one seed for every run when they
        differ by their segmenter runs, or by resampling).
    estimate : MarkerSet or None
        The method's own estimate of the scan with the first run's seed,
        points not resampled: the mean of the first runs for a method
        whose estimate averages several segmenter runs, else run 0 itself
        when the runs differ by seed. None for a MonteCarlo rebuilt from
        stored runs.
    """

    runs: np.ndarray
    units: str
    source: str
    seeds: np.ndarray
    estimate: MarkerSet | None = None

    @property
    def mean(self):
        """(13, 3) float : the mean marker of the runs."""
        return self.runs.mean(axis=0)

    @property
    def covariance(self):
        """(13, 3, 3) float : each marker's covariance over the runs (ddof 1)."""
        centred = self.runs - self.mean
        return np.einsum("rmi,rmj->mij", centred, centred) / max(len(self.runs) - 1, 1)

    @property
    def spread(self):
        """(13,) float : root-mean-square distance of the runs to their mean, input units."""
        return np.sqrt(((self.runs - self.mean) ** 2).sum(axis=2).mean(axis=0))

    def mean_markers(self, **kwargs):
        """The mean markers as a :class:`~geomark.markers.MarkerSet` (``kwargs`` passed on)."""
        return MarkerSet.from_array(self.mean, units=self.units, **kwargs)

    def mahalanobis_to_mean(self):
        """(r, 13) float : each run's Mahalanobis distance to its marker's mean (thesis Fig. 56).

        ``nan`` for a marker whose runs do not spread in every direction
        (it has no Mahalanobis distance).
        """
        return self._mahalanobis(self.mean)

    def mahalanobis_to(self, truth):
        """(r, 13) float : each run's Mahalanobis distance to the truth marker (thesis Fig. 57).

        Parameters
        ----------
        truth : MarkerSet
            In the scan's frame (its units may differ).
        """
        from .units import mm_per_unit

        return self._mahalanobis(
            truth.to_array() * mm_per_unit(truth.units) / mm_per_unit(self.units)
        )

    def _mahalanobis(self, targets):
        cov = self.covariance
        distances = np.full(self.runs.shape[:2], np.nan)
        for m in range(len(MARKER_NAMES)):
            try:
                distances[:, m] = mahalanobis(self.runs[:, m], targets[m], cov[m])
            except InputError:
                continue  # runs that do not spread in 3-D
        return distances


def monte_carlo(
    scan, *, runs=10, rng=None, source="auto", n_jobs=1, progress=None, method=None,
    **params,
):  # fmt: skip
    """Estimate one scan's markers ``runs`` times and keep every run.

    Parameters
    ----------
    scan : geomark.io.Scan or (n, 3) float
    runs : int
        Runs (thesis: 10), at least 2.
    rng : int or numpy.random.Generator, optional
        Seeds every run; the same rng gives the same runs.
    source : {"auto", "seeds", "bootstrap"}
        ``"seeds"``: every run reseeds the method's random stages;
        ``"bootstrap"``: one estimator seed, the scan's points resampled with
        replacement for every run; ``"auto"``: seeds, unless the method's
        markers do not change with its seed, then bootstrap.
    n_jobs : int
        Worker processes the whole-estimate runs (bootstrap, or an
        estimator without segmenter runs) are spread over.
    progress : bool, callable or None
        ``True``: a bar on stderr with rate and ETA; a callable: called with
        (done, total) as runs end; ``None`` (default): a bar when stderr is
        a terminal; ``False``: nothing.
    method : str, optional
        A method of :data:`geomark.estimate.METHODS` (default
        :data:`~geomark.estimate.DEFAULT_METHOD`).
    **params
        Passed to :func:`geomark.estimate.estimate_markers`.

    Returns
    -------
    MonteCarlo

    Notes
    -----
    A run is one run of the method's random stage. For an estimator that
    repeats its segmenter (``n_runs``, like :class:`~geomark.estimate.Maier2011`)
    that is one segmenter run, labelled and lifted alone, as in the thesis
    (whose estimate is then the mean of its runs): the estimator is fitted
    once with ``runs`` segmenter runs (or as many as the method averages,
    if more), so its preprocessing, projection, hull and skeleton, which do
    not read the seed, are computed once instead of ``runs`` times - the
    same runs as ``runs`` estimates from scratch, which
    ``tests/test_montecarlo.py`` checks. Whether the method reads its seed
    is read off those runs: identical runs mean it does not, and it is
    bootstrapped. Other estimators, and a caller's own ``n_runs``, are run
    whole, and "auto" tries two seeds first.
    """
    from .estimate import DEFAULT_METHOD, METHODS
    from .io import Scan

    method = DEFAULT_METHOD if method is None else method
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 2:
        raise InputError(f"expected runs as an integer of at least 2, got {runs!r}")
    if source not in SOURCES:
        raise InputError(f"expected source one of {SOURCES}, got {source!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs < 1:
        raise InputError(f"expected n_jobs as a positive integer, got {n_jobs!r}")
    if not isinstance(method, str) or method not in METHODS:
        raise InputError(f"expected method one of {sorted(METHODS)}, got {method!r}")
    if not isinstance(scan, Scan):
        scan = Scan(scan)
    rng = check_rng(rng)
    seeds = rng.integers(0, 2**31 - 1, size=int(runs))
    resample_seeds = rng.integers(0, 2**31 - 1, size=int(runs))
    job = dict(points=scan.points, units=scan.units, name=scan.name, method=method, params=params)
    with progress_callback(
        progress, total=int(runs), unit="run", desc=f"Monte Carlo {scan.name}"
    ) as on_done:
        done, estimate = [], None
        if source != "bootstrap" and _repeats_segmenter(METHODS[method], params):
            done, estimate = _segmenter_runs(scan, method, int(seeds[0]), int(runs), params)
            seeds = np.full(len(done), seeds[0])
            if source == "auto":
                reads_seed = any(not np.array_equal(run[0], done[0][0]) for run in done[1:])
                source = "seeds" if reads_seed else "bootstrap"
        elif source == "auto":
            # two seeded runs tell whether the method reads its seed at all
            done = [_run(job, seed, None) for seed in seeds[:2]]
            source = "bootstrap" if np.array_equal(done[0][0], done[1][0]) else "seeds"
        if source == "seeds":
            kept, tasks = done, [(seed, None) for seed in seeds[len(done) :]]
        else:
            kept, tasks = [], [(seeds[0], resample) for resample in resample_seeds]
            seeds = np.full(len(tasks), seeds[0])
        if on_done and kept:
            on_done(len(kept), int(runs))
        report = (lambda count, _: on_done(len(kept) + count, int(runs))) if on_done else None
        results = kept + map_in_processes(_run, [(job, *t) for t in tasks], n_jobs, on_done=report)
    if estimate is None:
        # whole estimates: run 0 when seeded, else the first seeded trial, else one more
        first = results[0] if source == "seeds" else done[0] if done else _run(job, seeds[0], None)
        estimate = first[2]
    return MonteCarlo(
        np.stack([result[0] for result in results]), results[0][1], source, seeds,
        MarkerSet.from_dict(estimate),
    )  # fmt: skip


def _repeats_segmenter(entry, params):
    """Whether the method's estimator runs its segmenter ``n_runs`` times in one fit.

    A caller's own ``n_runs`` makes every Monte-Carlo run an average of
    several segmenter runs; such runs are estimated whole.
    """
    names = set(entry.estimator._get_param_names())
    return {"n_runs", "depth_radius"} <= names and "n_runs" not in params


def _segmenter_runs(scan, method, seed, runs, params):
    """The ``runs`` segmenter runs of one estimate, each labelled and lifted alone,
    and the method's own estimate with that seed.

    Returns a list of what :func:`_run` returns, one per segmenter run, and
    the estimate's marker JSON: exactly what ``estimate_markers(scan,
    method=method, rng=seed)`` gives, as the mean of the first of the runs
    when the method averages several (an estimator's runs with one seed are
    the same whatever their number).
    """
    from .estimate import METHODS, estimate_markers

    entry = METHODS[method]
    preset = entry.estimator(**entry.params)
    averaged = int(preset.n_runs)
    radius = params.get("depth_radius", preset.depth_radius)
    estimate, stages = estimate_markers(
        scan, method=method, rng=seed, n_runs=max(runs, averaged), return_stages=True, **params
    )
    single = [stages.markers_of([run], depth_radius=radius) for run in stages.runs[:runs]]
    if averaged < runs:
        estimate = stages.markers_of(stages.runs[:averaged], depth_radius=radius)
    return [(m.to_array(), m.units, m.to_dict()) for m in single], estimate.to_dict()


def _run(job, seed, resample):
    """One run: (13, 3) markers, their units and marker JSON; the estimator seeded
    with ``seed``, the points resampled with ``resample`` when it is not None."""
    from .estimate import estimate_markers
    from .io import Scan

    points = job["points"]
    if resample is not None:
        draw = np.random.default_rng(int(resample)).integers(0, len(points), size=len(points))
        points = points[draw]
    scan = Scan(points, name=job["name"], units=job["units"])
    markers = estimate_markers(scan, method=job["method"], rng=int(seed), **job["params"])
    return markers.to_array(), markers.units, markers.to_dict()
