"""POD basis files (kind ``pod_basis``) and the reduced state x_r they define (paper eqs. 2, 6, 12).

Written by softfd_identify's POD (``softfd_identify.pod``), read here so that
``fem_sim`` can publish the reduced state for state-feedback identification
without depending on softfd_identify. Layout (docs/file_formats.md):

- ``V_rq`` (n, r_q), ``V_rv`` (n, r_v): orthonormal position and velocity
  modes (structure-preserving POD: U_r = V_r, eq. 6);
- ``q_ref`` (n,): the reference configuration the position modes are taken
  about (the rest shape), m;
- ``C_r`` (p, r): the reduced output matrix C V_r (eq. 12), C the
  end-effector selection of the state, and ``y_ref`` (p,) = C [q_ref; 0]:
  y ~ y_ref + C_r x_r (the positions are reduced about q_ref);
- ``sigma_q``, ``sigma_v``: singular values; ``x_scale`` (r,), ``x_center``
  (r,): the affine map of x_r onto the NN lattice's [-1, 1]^r.

x_r = [V_rq^T (q - q_ref); V_rv^T v], with q, v the flattened node positions
and velocities (n = 3N).
"""

from __future__ import annotations

import numpy as np

from softfd_sim import npz_io

KIND, VERSION = 'pod_basis', 1
ARRAYS = ('V_rq', 'V_rv', 'q_ref', 'C_r', 'y_ref', 'sigma_q', 'sigma_v', 'x_scale', 'x_center')


def load(path) -> tuple[dict, dict, str]:
    """Read a basis file: (arrays, metadata, basis_id); FileFormatError if it is not a valid one."""
    arrays, metadata, digest = npz_io.load(path, KIND, (VERSION,), required=ARRAYS)
    n = arrays['q_ref'].shape[0]
    if arrays['V_rq'].shape[0] != n or arrays['V_rv'].shape[0] != n:
        raise npz_io.FileFormatError(f'{path}: basis modes and q_ref disagree on the state size')
    return arrays, metadata, digest


def save(path, arrays: dict, metadata: dict) -> str:
    """Write a basis file; returns its id (content hash)."""
    return npz_io.save(path, KIND, VERSION, {name: arrays[name] for name in ARRAYS}, metadata)


class ReducedProjector:
    """x_r from the full state, for a basis; refuses a state of another size."""

    def __init__(self, arrays: dict, basis_id: str):
        self.V_rq, self.V_rv, self.q_ref = arrays['V_rq'], arrays['V_rv'], arrays['q_ref']
        self.basis_id = basis_id
        self.r_q = self.V_rq.shape[1]

    @property
    def n(self) -> int:
        return len(self.q_ref)

    def check_state_size(self, n: int) -> None:
        if n != self.n:
            raise ValueError(f'the POD basis is for a state of n = {self.n} (a mesh of {self.n // 3} nodes), '
                             f'this simulator has n = {n}: use the mesh the basis was computed on')

    def __call__(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.concatenate([self.V_rq.T @ (q - self.q_ref), self.V_rv.T @ v])
