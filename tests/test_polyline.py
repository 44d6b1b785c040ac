"""Polyline helpers (geomark.shape.polyline)."""

import numpy as np

from geomark.shape.polyline import (
    arc_lengths,
    extend_polyline,
    extend_to_height,
    point_along,
    polyline_coordinates,
    polyline_direction,
    polyline_length,
    project_onto_polyline,
)

L_SHAPE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])


def test_lengths_and_points_along():
    assert polyline_length(L_SHAPE) == 3.0 and polyline_length(L_SHAPE[:1]) == 0.0
    arc = arc_lengths(L_SHAPE)
    np.testing.assert_array_equal(arc, [0.0, 1.0, 3.0])
    np.testing.assert_array_equal(point_along(L_SHAPE, arc, 2.0), [1.0, 1.0])
    np.testing.assert_array_equal(point_along(L_SHAPE, arc, 9.0), [1.0, 2.0])  # stays at the end


def test_coordinates_relative_to_a_polyline():
    along, distance, feet = polyline_coordinates([[0.5, -1.0], [2.0, 1.5], [1.0, 3.0]], L_SHAPE)
    np.testing.assert_allclose(along, [0.5, 2.5, 3.0])
    np.testing.assert_allclose(distance, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(feet, [[0.5, 0.0], [1.0, 1.5], [1.0, 2.0]])
    np.testing.assert_allclose(project_onto_polyline([3.0, 1.0], L_SHAPE), [1.0, 1.0])
    np.testing.assert_allclose(project_onto_polyline([3.0, 1.0], L_SHAPE[:1]), [0.0, 0.0])
    np.testing.assert_allclose(project_onto_polyline([3.0, 1.0], np.zeros((0, 2))), [3.0, 1.0])


def test_direction_and_extensions():
    # the last half only: the first leg of the L does not bend it
    np.testing.assert_allclose(polyline_direction(L_SHAPE), [0.0, 1.0])
    assert polyline_direction(L_SHAPE[:1]) is None
    np.testing.assert_allclose(extend_polyline(L_SHAPE, 0.5)[-1], [1.0, 2.5])
    assert len(extend_polyline(L_SHAPE, 0.0)) == 3
    rising = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])  # column 0 is the height
    longer = extend_to_height(rising, 0.25, step=0.01)
    assert 0.25 <= longer[-1, 0] < 0.26 + 1e-9 and np.all(longer[:, 1] == 0.0)
    # a line already high enough, or one going down, is left as it is
    assert len(extend_to_height(rising, 0.1)) == 3
    assert len(extend_to_height(L_SHAPE[::-1] * [1.0, 0.2], 5.0)) == 3
