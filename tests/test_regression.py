"""The methods give the markers they gave when their reference was recorded.

tests/data/reference_markers.json holds the markers and flags of every
shipped sample, for both methods and two seeds, to 1e-9 mm. The ``skeleton``
entries are what geomark's default method gave just before maier2011 was
split into the stages of geomark.pipeline (issue 8; the method was then
called maier2011); the ``maier2011`` entries were recorded when that method
became the thesis' SOM-driven labelling (issue 10). A change that moves a
marker must be made on purpose, with the reference re-recorded in the same
commit. The anatomy checks of geomark.plausibility only add flags of their
own (``implausible:<rule>``); every other flag must be as recorded.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from generic import SAMPLES

from geomark.estimate import estimate_markers
from geomark.io import read_scan

REFERENCE = json.loads(
    (Path(__file__).resolve().parent / "data" / "reference_markers.json").read_text()
)
SCANS = sorted({key.split("|")[0] for key in REFERENCE})


@pytest.mark.parametrize("scan_name", SCANS)
def test_markers_and_flags_as_before(scan_name):
    scan = read_scan(SAMPLES / scan_name)
    for method in ("skeleton", "maier2011"):
        for rng in (0, 5):
            expected = REFERENCE[f"{scan_name}|{method}|{rng}"]
            markers = estimate_markers(scan, method=method, rng=rng)
            np.testing.assert_allclose(
                markers.to_array(), expected["markers"], rtol=0, atol=1e-9, err_msg=method
            )
            own = {
                name: [f for f in flags if not f.startswith("implausible:")]
                for name, flags in markers.flags.items()
            }
            assert own == expected["flags"], (method, rng)


def test_every_sample_and_case_is_covered():
    assert len(SCANS) == 6 and len(REFERENCE) == 24
