"""Realistic synthetic CAESAR-like subjects and simulated scanners, with truth.

An optional extra (``pip install geomark[synth]``: torch, anny, tqdm). Bodies
come from the anny parametric body model fitted to real adults of ANSUR II;
their CAESAR landmarks are template vertices, their truth markers come from
those landmarks through :mod:`geomark.truth`, and simulated whole-body or
flash-LADAR scanners turn them into point clouds.

Importing this package needs neither torch nor anny; building a body does.

Examples
--------
Ten subjects scanned by the whole-body scanner (about 4 s each)::

    import geomark.synth as synth
    paths = synth.generate_population(10, "out", seed=0)
"""

from ..ansur import load_ansur
from ..classify import lda_accuracy
from .body import Pose, make_body, sample_pose
from .generate import (
    Subject,
    generate_population,
    make_samples,
    make_scan,
    make_subject,
    write_subject,
)
from .population import SITES, draw_person, fit_bodies
from .scanner import scan_body
from .yardstick import POPULATIONS, PopulationSpec, degrade_scan

__all__ = [
    "POPULATIONS",
    "SITES",
    "PopulationSpec",
    "degrade_scan",
    "Pose",
    "Subject",
    "draw_person",
    "fit_bodies",
    "generate_population",
    "lda_accuracy",
    "load_ansur",
    "make_body",
    "make_samples",
    "make_scan",
    "make_subject",
    "sample_pose",
    "scan_body",
    "write_subject",
]
