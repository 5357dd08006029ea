"""Proper orthogonal decomposition of the trunk's state (paper eqs. 2-6 and 12, Section IV-D1).

Structure preserving: positions and velocities are reduced separately, so
x_r = [x_rq; x_rv] keeps the meaning "position modes, velocity modes":

    S_q = [q(t_1) - q_ref, ..., q(t_s) - q_ref] = V Sigma Omega^T  (eqs. 4-5, economy SVD),
    V_rq = first r_q columns of V,   U_rq = V_rq  (eq. 6),   likewise S_v -> V_rv,
    x_r = [V_rq^T (q - q_ref); V_rv^T v],   C_r = C V_r  (eq. 12),   y ~ y_ref + C_r x_r.

Positions are taken about the reference shape q_ref (the rest shape): without
it the first position mode would only carry the mean shape. r_q and r_v come
from a count (the paper: 3 + 3) or a captured-energy criterion
(sum_{k<=r} sigma_k^2 / sum sigma_k^2 >= energy). C is the end-effector
selection: y = [mean of q over the cap's top nodes; mean of v over them].

`PODBasis.fit` also records the affine map of x_r onto the RBF lattice's
[-1, 1]^r, x_center and x_scale, from the training range with a margin.
The scale is shared within each group (one for the position modes, one for
the velocity modes: ``scaling='group'``, the default), so the Gaussians stay
round in the physical metric (the modes are orthonormal: |dx_rq| = |dq|)
and a mode of small amplitude is not stretched over the whole lattice
together with its measurement noise. (Per mode, ``scaling='mode'``, the
axial modes' noise reached 0.4 lattice units with 0.2 mm/s of velocity
noise and training failed: BENCHMARKS.md.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from softfd_sim import basis_file
from softfd_sim.pod_modes import modes


def selection_matrix(n: int, ee_nodes: np.ndarray) -> np.ndarray:
    """(3, n) matrix averaging the xyz of ``ee_nodes`` in a flattened (N, 3) vector: y_pos = C_q q."""
    C = np.zeros((3, n))
    for axis in range(3):
        C[axis, 3 * np.asarray(ee_nodes) + axis] = 1.0 / len(ee_nodes)
    return C


@dataclass
class PODBasis:
    V_rq: np.ndarray
    V_rv: np.ndarray
    q_ref: np.ndarray
    C_r: np.ndarray
    y_ref: np.ndarray
    sigma_q: np.ndarray
    sigma_v: np.ndarray
    x_center: np.ndarray
    x_scale: np.ndarray
    energy_q: float = float('nan')
    energy_v: float = float('nan')
    basis_id: str = ''

    @classmethod
    def fit(cls, q: np.ndarray, v: np.ndarray, q_ref: np.ndarray, ee_nodes: np.ndarray,
            r_q: int | None = 3, r_v: int | None = 3, energy: float | None = None,
            margin: float = 0.1, scaling: str = 'group') -> 'PODBasis':
        """From snapshots q, v (s, n) (rows are snapshots, as in the snapshot file)."""
        q, v = np.asarray(q, float), np.asarray(v, float)
        if q.ndim != 2 or q.shape != v.shape or q.shape[1] != len(q_ref):
            raise ValueError(f'snapshots must be (s, n) with n = len(q_ref); got q {q.shape}, v {v.shape}')
        counts = (None, None) if energy is not None else (r_q, r_v)
        V_rq, sigma_q, e_q = modes((q - q_ref).T, counts[0], energy)
        V_rv, sigma_v, e_v = modes(v.T, counts[1], energy)
        C_q = selection_matrix(len(q_ref), ee_nodes)
        C_r = scipy.linalg.block_diag(C_q @ V_rq, C_q @ V_rv)
        y_ref = np.concatenate([C_q @ q_ref, np.zeros(3)])
        x = np.hstack([(q - q_ref) @ V_rq, v @ V_rv])
        lo, hi = x.min(axis=0), x.max(axis=0)
        half = np.maximum((hi - lo) / 2, 1e-12) * (1 + margin)
        if scaling == 'group':
            r_q = V_rq.shape[1]
            half = np.concatenate([np.full(r_q, half[:r_q].max()), np.full(len(half) - r_q, half[r_q:].max())])
        elif scaling != 'mode':
            raise ValueError(f"scaling must be 'group' or 'mode', got {scaling!r}")
        return cls(V_rq, V_rv, np.asarray(q_ref, float), C_r, y_ref, sigma_q, sigma_v, (hi + lo) / 2, half,
                   e_q, e_v)

    @property
    def r_q(self) -> int:
        return self.V_rq.shape[1]

    @property
    def r(self) -> int:
        return self.V_rq.shape[1] + self.V_rv.shape[1]

    def project(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """x_r (..., r) of states q, v (..., n)."""
        return np.concatenate([(q - self.q_ref) @ self.V_rq, v @ self.V_rv], axis=-1)

    def reconstruct(self, x_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """q ~ q_ref + V_rq x_rq, v ~ V_rv x_rv."""
        return self.q_ref + x_r[..., :self.r_q] @ self.V_rq.T, x_r[..., self.r_q:] @ self.V_rv.T

    def to_lattice(self, x_r: np.ndarray) -> np.ndarray:
        """z = (x_r - x_center) / x_scale: the training range onto [-1, 1]^r (within the margin)."""
        return (x_r - self.x_center) / self.x_scale

    def save(self, path, metadata: dict) -> str:
        arrays = {name: getattr(self, name) for name in basis_file.ARRAYS}
        meta = {'energy_q': self.energy_q, 'energy_v': self.energy_v, **metadata}
        self.basis_id = basis_file.save(path, arrays, meta)
        return self.basis_id

    @classmethod
    def load(cls, path) -> 'PODBasis':
        arrays, metadata, basis_id = basis_file.load(path)
        return cls(**{name: arrays[name] for name in basis_file.ARRAYS},
                   energy_q=metadata.get('energy_q', float('nan')),
                   energy_v=metadata.get('energy_v', float('nan')), basis_id=basis_id)
