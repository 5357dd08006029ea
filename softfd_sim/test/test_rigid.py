"""Rigid transforms: Kabsch fit and quaternion conversions."""

import numpy as np

from softfd_sim.rigid import kabsch, matrix_to_quaternion, quaternion_to_matrix


def test_quaternion_round_trip_over_random_rotations_including_half_turns():
    rng = np.random.default_rng(0)
    qs = rng.normal(size=(500, 4))
    qs = np.vstack([qs, [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]])   # 180 deg and identity
    for q in qs:
        R = quaternion_to_matrix(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(R)), R, atol=1e-12)


def test_quaternion_of_a_rotation_about_z():
    a = 0.7
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    np.testing.assert_allclose(matrix_to_quaternion(R), [0, 0, np.sin(a / 2), np.cos(a / 2)], atol=1e-15)


def test_kabsch_recovers_a_transform_exactly():
    rng = np.random.default_rng(1)
    points = rng.normal(size=(6, 3))
    R = quaternion_to_matrix(rng.normal(size=4))
    t = rng.normal(size=3)
    R_fit, t_fit = kabsch(points, points @ R.T + t)
    np.testing.assert_allclose(R_fit, R, atol=1e-12)
    np.testing.assert_allclose(t_fit, t, atol=1e-12)
