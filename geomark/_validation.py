"""Input validation shared by every module: one place, one style of message."""

from __future__ import annotations

import numbers

import numpy as np

from .errors import InputError


def check_points(points, *, dim=3, min_points=1, name="points", error=InputError):
    """Return ``points`` as a finite (n, dim) float64 array or raise ``error``.

    Messages say what was expected and what was found, on one line.
    """
    if np.iscomplexobj(points):
        raise error(f"expected {name} as real numbers, got complex values")
    try:
        points = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise error(f"expected {name} as an (n, {dim}) number array, got {exc}") from None
    if points.ndim != 2 or points.shape[1] != dim:
        raise error(f"expected {name} as an (n, {dim}) array, got shape {points.shape}")
    if len(points) < min_points:
        raise error(f"expected at least {min_points} {name}, got {len(points)}")
    # one pass over the whole array (rows are counted only when it fails)
    if not np.isfinite(points).all():
        bad = ~np.isfinite(points).all(axis=1)
        raise error(
            f"expected finite {name}, got {int(bad.sum())} of {len(points)} rows with NaN or inf"
        )
    return points


def check_positive_int(value, name):
    """``value`` as an int if it is a positive integer (not a bool), else InputError.

    >>> check_positive_int(0, "n_runs")
    Traceback (most recent call last):
    ...
    geomark.errors.InputError: expected n_runs as a positive integer, got 0
    """
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < 1:
        raise InputError(f"expected {name} as a positive integer, got {value!r}")
    return int(value)


def check_rng(rng):
    """A :class:`numpy.random.Generator` from ``rng``: the one way geomark reads a seed.

    Accepts None, a non-negative int, a Generator (returned as it is), or a
    legacy :class:`numpy.random.RandomState` (what scikit-learn's
    ``check_random_state`` hands estimators), which yields a seed.

    >>> int(check_rng(0).integers(1000)) == int(check_rng(0).integers(1000))
    True
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None:
        return np.random.default_rng()
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, (bool, np.bool_)):
        if rng < 0:
            raise InputError(f"expected rng as a non-negative int seed, got {rng}")
        return np.random.default_rng(int(rng))
    if isinstance(rng, np.random.RandomState):
        return np.random.default_rng(rng.randint(2**31 - 1))
    raise InputError(
        "expected rng as a non-negative int, a numpy Generator, a RandomState or None, "
        f"got {type(rng).__name__}"
    )
