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


def _offset_sets(offset, n=3, **kwargs):
    truth = MarkerSet.from_array(np.zeros((13, 3)))
    return [MarkerSet.from_array(np.tile(offset, (13, 1)), **kwargs) for _ in range(n)], [truth] * n


def test_bias_is_along_the_body_axes_and_coronal_error_drops_depth():
    # a scan whose x axis points to the subject's back (the frame's rotation
    # holds the CAESAR axes - left, back, up - in input coordinates)
    turned = {"rotation": [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]}
    estimated, truth = _offset_sets([6.0, 8.0, 0.0], frame=turned)
    table = error_table(estimated, truth)
    head = next(row for row in table["rows"] if row["name"] == "head")
    # 6 mm along input x = 6 mm towards the back; 8 mm along input y = 8 mm left
    assert head["bias"] == pytest.approx([8.0, 6.0, 0.0])
    assert head["mean"] == pytest.approx(10.0) and head["coronal_mean"] == pytest.approx(8.0)
    assert table["offsets"].shape == (3, 13, 3)


def test_table9_columns_per_group():
    truth = MarkerSet.from_array(np.zeros((13, 3)))
    estimated = [MarkerSet.from_array(np.full((13, 3), d / np.sqrt(3))) for d in (2.0, 4.0, 9.0)]
    table = error_table(estimated, [truth] * 3, groups=["italy", "italy", "netherlands"])
    rows = {(row["group"], row["name"]): row for row in table["rows"]}
    assert {group for group, _ in rows} == {"all", "italy", "netherlands"}
    knee = rows[("all", "left_knee")]
    assert (knee["min"], knee["max"]) == pytest.approx((2.0, 9.0))
    assert knee["median"] == pytest.approx(4.0) and knee["mean"] == pytest.approx(5.0)
    # sample variance of 2, 4, 9: ((3² + 1² + 4²) / 2) = 13
    assert knee["variance"] == pytest.approx(13.0)
    assert rows[("italy", "all")]["n"] == 26 and rows[("italy", "all")]["mean"] == pytest.approx(3)
    assert rows[("netherlands", "head")]["variance"] == 0.0
    assert format_error_table(table, group="italy").count("\n| ") == 14
    with pytest.raises(InputError, match="one group per pair"):
        error_table(estimated, [truth] * 3, groups=["italy"])


def test_thesis_table9_rows_agree_with_its_ranges():
    from geomark.evaluate import THESIS_TABLE9_ROWS

    for name, (mean, low, high, median, variance) in THESIS_TABLE9_ROWS.items():
        assert low <= median <= high and low <= mean <= high and variance > 0
        joint = name.rpartition("_")[2]
        bounds = [float(v) for v in THESIS_TABLE9[joint].split("–")]
        assert min(bounds) - 0.5 <= mean <= max(bounds) + 0.5, name


def test_flag_summary_counts_caught_and_missed_gross_errors():
    from geomark.evaluate import flag_summary

    flagged = MarkerSet.from_array(np.zeros((13, 3)), flags={"left_hip": ["implausible:side"]})
    plain = MarkerSet.from_array(np.zeros((13, 3)))
    errors = np.full((2, 13), 10.0)
    errors[0, 7] = 130.0  # flagged and far off: caught
    errors[1, 7] = 140.0  # far off, no flag: missed
    errors[1, 0] = 60.0  # gross, no flag
    summary = flag_summary([flagged, plain], errors)
    assert summary["gross"] == 3 and summary["gross_flagged"] == pytest.approx(1 / 3)
    assert (summary["far"], summary["far_unflagged"]) == (2, 1)
    assert summary["good"] == 23 and summary["good_flagged"] == 0.0
    with pytest.raises(InputError, match="errors"):
        flag_summary([flagged], errors)


def test_evaluate_markers_rows_all_then_sites_then_genders():
    from geomark.evaluate import evaluate_markers, format_evaluation

    truth = [MarkerSet.from_array(np.zeros((13, 3))) for _ in range(4)]
    # 10, 20, 30, 40 mm off along "up" (z), every marker of a scan alike
    estimated = [
        MarkerSet.from_array(np.tile([0.0, 0.0, 10.0 * (k + 1)], (13, 1))) for k in range(4)
    ]
    result = evaluate_markers(
        estimated, truth, sites=["a", "b", "a", "b"], genders=["male", "male", "female", "male"]
    )
    groups = list(dict.fromkeys(row["group"] for row in result["rows"]))
    assert groups == ["all", "a", "b", "female", "male"]
    means = {row["group"]: row["mean"] for row in result["rows"] if row["name"] == "all"}
    assert means == pytest.approx({"all": 25.0, "a": 20.0, "b": 30.0, "female": 30.0,
                                   "male": 70 / 3})  # fmt: skip
    head = next(r for r in result["rows"] if r["group"] == "all" and r["name"] == "head")
    assert head["bias"] == pytest.approx([0.0, 0.0, 25.0]) and head["coronal_mean"] == 25.0
    # 10 and 20 mm are good markers (< 25), 30 and 40 neither good nor gross
    assert result["flags"]["good"] == 26 and result["flags"]["gross"] == 0
    text = format_evaluation(result | {"scans": ["s0", "s1", "s2", "s3"]})
    assert text.startswith("4 scans") and "[female]" in text
