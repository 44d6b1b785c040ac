"""Monte Carlo over marker estimates (thesis §4.2): spread, means, covariances.

The thesis ran its estimator ten times per subject, each run with a new
seed of its only random stage (the SOM), and studied the distribution of
the markers: means, covariances, normality, Mahalanobis distances
(:mod:`geomark.stats`). A run here differs by the seed of every random
stage. A method whose markers do not depend on its seed (geomark's default
rules read the medial axis, not the SOM) would show a spread of exactly
zero that way; it gets its spread from resampling the scan's points instead
(a bootstrap: the same number of points drawn with replacement), and the
result says which of the two it was.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ._parallel import map_in_processes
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
        The estimator seed of each run.
    """

    runs: np.ndarray
    units: str
    source: str
    seeds: np.ndarray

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


def monte_carlo(scan, *, runs=10, rng=None, source="auto", n_jobs=1, method="maier2011", **params):
    """Estimate one scan's markers ``runs`` times and keep every run.

    Parameters
    ----------
    scan : geomark.io.Scan or (n, 3) float
    runs : int
        Runs (thesis: 10), at least 2.
    rng : int or numpy.random.Generator, optional
        Seeds every run; the same rng gives the same runs.
    source : {"auto", "seeds", "bootstrap"}
        ``"seeds"``: run r uses its own estimator seed; ``"bootstrap"``: one
        estimator seed, the scan's points resampled with replacement for
        every run; ``"auto"``: seeds, unless the first two runs give the same
        markers (the method ignores its seed), then bootstrap.
    n_jobs : int
        Worker processes the runs are spread over.
    method : str
        A method of :data:`geomark.estimate.METHODS`.
    **params
        Passed to :func:`geomark.estimate.estimate_markers`.

    Returns
    -------
    MonteCarlo
    """
    from .io import Scan

    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 2:
        raise InputError(f"expected runs as an integer of at least 2, got {runs!r}")
    if source not in SOURCES:
        raise InputError(f"expected source one of {SOURCES}, got {source!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs < 1:
        raise InputError(f"expected n_jobs as a positive integer, got {n_jobs!r}")
    if not isinstance(scan, Scan):
        scan = Scan(scan)
    rng = check_rng(rng)
    seeds = rng.integers(0, 2**31 - 1, size=int(runs))
    resample_seeds = rng.integers(0, 2**31 - 1, size=int(runs))
    job = dict(points=scan.points, units=scan.units, name=scan.name, method=method, params=params)
    done = []
    if source == "auto":
        # two seeded runs tell whether the method reads its seed at all
        done = [_run(job, seed, None) for seed in seeds[:2]]
        source = "bootstrap" if np.array_equal(done[0][0], done[1][0]) else "seeds"
        if source == "bootstrap":
            done = []
    if source == "seeds":
        tasks = [(seed, None) for seed in seeds[len(done) :]]
    else:
        tasks = [(seeds[0], resample) for resample in resample_seeds]
    results = done + map_in_processes(_run, [(job, *task) for task in tasks], n_jobs)
    markers = np.stack([result[0] for result in results])
    used = seeds if source == "seeds" else np.full(len(results), seeds[0])
    return MonteCarlo(markers, results[0][1], source, used)


def _run(job, seed, resample):
    """(13, 3) markers of one run and their units: the estimator seeded with
    ``seed``, the points resampled with ``resample`` when it is not None."""
    from .estimate import estimate_markers
    from .io import Scan

    points = job["points"]
    if resample is not None:
        draw = np.random.default_rng(int(resample)).integers(0, len(points), size=len(points))
        points = points[draw]
    scan = Scan(points, name=job["name"], units=job["units"])
    markers = estimate_markers(scan, method=job["method"], rng=int(seed), **job["params"])
    return markers.to_array(), markers.units
