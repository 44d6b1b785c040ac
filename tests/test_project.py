"""Coronal frame and normalised space (geomark.project)."""

import numpy as np
import pytest

from geomark.errors import InputError, NotAHumanScanError
from geomark.project import coronal_frame, from_normalised, to_normalised


def _box(rng, sizes=(300.0, 100.0, 1700.0), n=4000):
    """Uniform points in an axis-aligned box: breadth x, depth y, height z, floor z=0."""
    points = rng.uniform(0, 1, (n, 3)) * sizes
    points[:, :2] -= np.array(sizes[:2]) / 2
    return points


def test_axes_follow_height_breadth_depth_with_caesar_signs():
    points = _box(np.random.default_rng(0))
    frame = coronal_frame(points)
    # PC1 = up (+z), PC2 = subject's left (+x), PC3 = e1 x e2 = back (+y)
    np.testing.assert_allclose(frame.axes, np.eye(3)[[2, 0, 1]], atol=0.02)
    assert np.linalg.det(frame.axes) == pytest.approx(1.0)
    assert frame.variances[0] > frame.variances[1] > frame.variances[2]


@pytest.mark.parametrize("flip", [np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])])
def test_sign_resolved_by_reference_directions(flip):
    points = _box(np.random.default_rng(1))
    # mirrored clouds: PCA alone cannot tell; the reference directions can
    frame = coronal_frame(points @ flip, up=flip[2], left=flip[0])
    np.testing.assert_allclose(np.abs(frame.axes[0] @ flip[2]), 1.0, atol=1e-3)
    assert frame.axes[0] @ flip[2] > 0 and frame.axes[1] @ flip[0] > 0


def test_normalised_space_has_feet_at_zero_and_head_at_one():
    points = _box(np.random.default_rng(2))
    frame = coronal_frame(points)
    uv = to_normalised(points, frame)
    assert uv.shape == (len(points), 2)
    assert uv[:, 0].min() == pytest.approx(0.0, abs=1e-12)
    assert uv[:, 0].max() == pytest.approx(1.0)
    # same scale on both axes: a 300 mm wide box of ~1700 mm height
    assert np.ptp(uv[:, 1]) == pytest.approx(300.0 / 1700.0, rel=0.02)
    assert abs(uv[:, 1].mean()) < 1e-12


def test_from_normalised_is_the_exact_inverse():
    rng = np.random.default_rng(3)
    points = _box(rng) @ np.linalg.qr(rng.normal(size=(3, 3)))[0].T + [5.0, -7.0, 11.0]
    frame = coronal_frame(points)
    local = to_normalised(points, frame, with_depth=True)
    back = from_normalised(local[:, :2], frame, depth=local[:, 2])
    np.testing.assert_allclose(back, points, atol=1e-9)


def test_from_normalised_without_depth_lies_in_the_centroid_coronal_plane():
    points = _box(np.random.default_rng(4))
    frame = coronal_frame(points)
    back = from_normalised(np.array([[0.5, 0.0], [1.0, 0.05]]), frame)
    np.testing.assert_allclose((back - frame.centre) @ frame.axes[2], 0.0, atol=1e-9)
    np.testing.assert_allclose(back[:, 2], [850.0, 1700.0], atol=20.0)


def test_bad_inputs_raise_clear_errors():
    with pytest.raises(InputError, match="expected points as an"):
        coronal_frame(np.zeros((10, 2)))
    with pytest.raises(NotAHumanScanError, match="height extent"):
        coronal_frame(np.ones((10, 3)))
    with pytest.raises(InputError, match="non-zero 3-vector"):
        coronal_frame(_box(np.random.default_rng(5)), up=(0, 0, 0))
