"""The kitchen geometry's fast paths give the answers of the general ones."""

import numpy as np

from gazebench.envs.kitchen.geometry import (
    _SMALL_POINTS,
    axis_angle_quat,
    points_in_polygon,
    quat_to_mat,
    quats_to_mats,
    rect_corners,
)


def test_quats_to_mats_is_quat_to_mat_of_each():
    rng = np.random.default_rng(0)
    quats = [tuple(rng.normal(size=4)) for _ in range(50)]
    quats += [(1.0, 0.0, 0.0, 0.0), axis_angle_quat((0, 0, 1), 0.7), (2.0, 0.0, 0.0, 0.0)]
    mats = quats_to_mats(quats)
    assert mats.shape == (len(quats), 3, 3)
    for q, m in zip(quats, mats, strict=True):
        np.testing.assert_allclose(m, quat_to_mat(q), rtol=0, atol=1e-15)
        np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)


def test_small_point_sets_match_the_vectorised_even_odd_test():
    """The plain-Python path (up to _SMALL_POINTS points) against numpy's, on a concave
    polygon, with points on its vertices, on its edges and on horizontal edges' lines."""
    polygon = np.array([[0, 0], [4, 0], [4, 3], [2, 1.5], [1, 3], [0, 3]], dtype=float)
    rng = np.random.default_rng(1)
    points = np.concatenate(
        [
            rng.uniform(-1, 5, size=(400, 2)),
            polygon,  # the vertices
            (polygon + np.roll(polygon, -1, axis=0)) / 2,  # edge midpoints
            np.column_stack([rng.uniform(-1, 5, 20), np.full(20, 3.0)]),  # on the top edges
        ]
    )
    assert len(points) > _SMALL_POINTS
    reference = points_in_polygon(points, polygon)  # numpy's path
    assert 0 < reference.sum() < len(points)
    for start in range(0, len(points), 4):  # a rectangle's worth at a time: the fast path
        chunk = points[start : start + 4]
        np.testing.assert_array_equal(
            points_in_polygon(chunk, polygon), reference[start : start + 4]
        )
    quad = rect_corners(2.0, 0.7, 0.3, 0.2, 0.4)
    assert points_in_polygon(quad, polygon).all()
    assert points_in_polygon(quad + 10.0, polygon).sum() == 0
