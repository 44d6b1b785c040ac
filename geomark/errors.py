"""Exceptions raised by geomark.

Every error geomark raises on purpose derives from :class:`GeomarkError`, so a
caller (and the CLI) can catch one base class and print its one-line message.
The subclasses also derive from :class:`ValueError` or :class:`OSError` where
that is what they are, so generic code that catches those keeps working.
"""


class GeomarkError(Exception):
    """Base class of every error geomark raises deliberately."""


class InputError(GeomarkError, ValueError):
    """An argument has the wrong shape, type, range or content."""


class ScanReadError(GeomarkError, OSError):
    """A scan file is missing, unreadable, empty or not a point cloud."""


class LandmarkError(GeomarkError, ValueError):
    """A landmark file is malformed or lacks the landmarks a marker needs."""


class NotAHumanScanError(GeomarkError, ValueError):
    """The point cloud cannot be a standing person (too small, flat, a box...)."""


class MissingExtraError(GeomarkError, ImportError):
    """An optional dependency is needed; the message names the extra to install."""


def require(module, extra):
    """Import ``module`` or raise :class:`MissingExtraError` naming ``extra``.

    Heavy optional dependencies (torch, anny, dask) are imported late, only
    when the feature that needs them is used.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{module!r} is needed here but is not installed: "
            f"pip install 'geomark[{extra}]' ({exc})"
        ) from None
