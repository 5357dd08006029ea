"""Rigid transforms: least-squares fit of two point sets (Kabsch / Horn), rotation <-> quaternion."""

from __future__ import annotations

import numpy as np


def kabsch(reference: np.ndarray, current: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising sum |R reference_k + t - current_k|^2 for (K, 3) points, det R = +1."""
    ref_c, cur_c = reference.mean(axis=0), current.mean(axis=0)
    return kabsch_from_covariance((reference - ref_c).T @ (current - cur_c), ref_c, cur_c)


def kabsch_from_covariance(H: np.ndarray, ref_c: np.ndarray, cur_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`kabsch` from the point sets' cross-covariance H = sum (reference_k - ref_c)(current_k - cur_c)^T (3, 3)
    and their centroids (3,) (a caller that has them in closed form: `softfd_sim.reduced_trunk`)."""
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return R, cur_c - R @ ref_c


def quaternion_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w); ValueError if it is not finite or has zero norm."""
    q = np.asarray(q, float)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f'not a valid quaternion (x, y, z, w): {q.tolist()}')
    x, y, z, w = q / norm
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def matrix_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd: divide by the largest component)."""
    tr = np.trace(R)
    k = int(np.argmax([R[0, 0], R[1, 1], R[2, 2], tr]))
    if k == 3:
        w = np.sqrt(1.0 + tr) / 2
        q = np.array([(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
                      (R[1, 0] - R[0, 1]) / (4 * w), w])
    else:
        i, j, m = k, (k + 1) % 3, (k + 2) % 3
        big = np.sqrt(1.0 + R[i, i] - R[j, j] - R[m, m]) / 2
        q = np.empty(4)
        q[i] = big
        q[j] = (R[j, i] + R[i, j]) / (4 * big)
        q[m] = (R[m, i] + R[i, m]) / (4 * big)
        q[3] = (R[m, j] - R[j, m]) / (4 * big)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q
