"""geomark: anthropometric joint-centre markers from 3-D body-scan point clouds.

>>> import geomark as gm
>>> gm.MARKER_NAMES[:3]
('head', 'left_shoulder', 'right_shoulder')
"""

from . import classify, evaluate, pipeline, stats
from .cluster import SOM1D
from .errors import (
    GeomarkError,
    InputError,
    LandmarkError,
    MissingExtraError,
    NotAHumanScanError,
    ScanReadError,
)
from .estimate import METHODS, Maier2011, MarkerEstimator, estimate_markers, register_method
from .features import FEATURE_NAMES, segment_features
from .io import Landmarks, Scan, read_landmarks, read_markers, read_scan, write_markers
from .label import LabelRules
from .markers import MARKER_NAMES, MarkerSet
from .preprocess import prepare_scan
from .truth import truth_markers

__version__ = "0.1.0"

__all__ = [
    "classify",
    "evaluate",
    "stats",
    "FEATURE_NAMES",
    "MARKER_NAMES",
    "METHODS",
    "SOM1D",
    "LabelRules",
    "Maier2011",
    "MarkerEstimator",
    "estimate_markers",
    "pipeline",
    "register_method",
    "GeomarkError",
    "InputError",
    "LandmarkError",
    "Landmarks",
    "MarkerSet",
    "MissingExtraError",
    "NotAHumanScanError",
    "Scan",
    "ScanReadError",
    "prepare_scan",
    "read_landmarks",
    "read_markers",
    "read_scan",
    "segment_features",
    "truth_markers",
    "write_markers",
]
