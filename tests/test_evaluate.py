"""Marker errors and the Table 9-style table (geomark.evaluate)."""

import numpy as np
import pytest

from geomark.errors import InputError
from geomark.evaluate import THESIS_TABLE9, error_table, format_error_table, marker_errors
from geomark.markers import MarkerSet


def test_marker_errors_in_mm_whatever_the_units():
    truth = MarkerSet.from_array(np.zeros((13, 3)), units="mm")
    shifted = MarkerSet.from_array(np.full((13, 3), 0.003), units="m")  # 3 mm per axis
    np.testing.assert_allclose(marker_errors(shifted, truth), 3.0 * np.sqrt(3))
    in_cm = MarkerSet.from_array(np.full((13, 3), 0.4), units="cm")  # 4 mm per axis
    np.testing.assert_allclose(marker_errors(in_cm, shifted), np.sqrt(3))
    with pytest.raises(InputError, match="units"):
        marker_errors(MarkerSet.from_array(np.zeros((13, 3)), units="inch"), truth)


def test_missing_markers_are_nan_and_left_out_of_the_table():
    truth = MarkerSet.from_array(np.zeros((13, 3)))
    partial = MarkerSet({"head": [3.0, 4.0, 0.0]})
    errors = marker_errors(partial, truth)
    assert errors[0] == 5.0 and np.isnan(errors[1:]).all()
    rows = {row["name"]: row for row in error_table([partial], [truth])["rows"]}
    assert rows["all"]["n"] == 1 and rows["all"]["mean"] == 5.0
    assert rows["left_knee"]["n"] == 0 and np.isnan(rows["left_knee"]["mean"])


def test_error_table_and_its_markdown():
    truth = MarkerSet.from_array(np.zeros((13, 3)), units="mm")
    shifted = MarkerSet.from_array(np.full((13, 3), 0.003), units="m")
    table = error_table([shifted, truth], [truth, truth])
    assert table["errors"].shape == (2, 13)
    rows = {row["name"]: row for row in table["rows"]}
    assert rows["head"]["mean"] == pytest.approx(1.5 * np.sqrt(3))
    assert rows["head"]["median"] == pytest.approx(1.5 * np.sqrt(3))
    assert rows["head"]["max"] == pytest.approx(3.0 * np.sqrt(3))
    assert rows["all"]["n"] == 26 and rows["left_hip"]["thesis"] == "64–75"
    assert rows["all"]["thesis"] == THESIS_TABLE9["all"] == "36.5"
    text = format_error_table(table, title="t")
    assert text.startswith("**t**") and text.count("\n| ") == 15 and "| all | 26 |" in text
    with pytest.raises(InputError, match="equally many"):
        error_table([truth], [])
