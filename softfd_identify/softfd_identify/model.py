"""The constant RBF model of eq. (16), f_r(x) ~ W1_bar^T S(x), g_r(x) ~ W2_bar^T S(x), and its file.

A model file (kind ``model``, docs/file_formats.md) holds the constant
weights of only the nodes training reached (the rest are zero), in single
precision (the weights are known to far fewer digits than that), compressed;
the lattice specification; and what is needed to use it on the robot: the
POD basis's C_r, y_ref, x_center, x_scale and basis id. Its content hash is
the ``model_id`` the monitor reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice
from softfd_sim import npz_io

KIND, VERSION = 'model', 1
ARRAYS = ('nodes', 'W1_bar', 'W2_bar', 'lattice', 'C_r', 'y_ref', 'x_center', 'x_scale')


@dataclass
class ConstantModel:
    spec: LatticeSpec
    nodes: np.ndarray          # (K,) sorted lattice indices of the stored nodes
    W1_bar: np.ndarray         # (K, r)
    W2_bar: np.ndarray         # (K, r, m)
    C_r: np.ndarray            # (p, r)
    y_ref: np.ndarray          # (p,)
    x_center: np.ndarray       # (r,)
    x_scale: np.ndarray        # (r,)
    basis_id: str = ''
    model_id: str = ''
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self._lattice = RBFLattice(self.spec)

    @classmethod
    def from_weights(cls, spec: LatticeSpec, W1_bar: np.ndarray, W2_bar: np.ndarray, reached: np.ndarray,
                     basis, metadata: dict | None = None) -> 'ConstantModel':
        """From full (N, r), (N, r, m) averaged weights, keeping the ``reached`` nodes; ``basis`` a PODBasis."""
        nodes = np.flatnonzero(reached)
        return cls(spec, nodes, W1_bar[nodes].astype(np.float32), W2_bar[nodes].astype(np.float32),
                   basis.C_r, basis.y_ref, basis.x_center, basis.x_scale, basis.basis_id,
                   metadata=dict(metadata or {}))

    @property
    def r(self) -> int:
        return self.W1_bar.shape[1]

    @property
    def m(self) -> int:
        return self.W2_bar.shape[2]

    def f_g(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f_r(x) (r,), g_r(x) (r, m)) of the constant model at a reduced state x (r,)."""
        idx, s = self._lattice.active((np.asarray(x, float) - self.x_center) / self.x_scale)
        rows = np.searchsorted(self.nodes, idx)
        rows = np.minimum(rows, len(self.nodes) - 1)
        present = self.nodes[rows] == idx
        rows, s = rows[present], s[present]
        return s @ self.W1_bar[rows], np.einsum('k,krm->rm', s, self.W2_bar[rows])

    def save(self, path, metadata: dict | None = None) -> str:
        lattice = np.array([self.spec.dim, self.spec.n_per_dim, self.spec.eta, self.spec.cutoff])
        arrays = {'nodes': self.nodes, 'W1_bar': self.W1_bar, 'W2_bar': self.W2_bar, 'lattice': lattice,
                  'C_r': self.C_r, 'y_ref': self.y_ref, 'x_center': self.x_center, 'x_scale': self.x_scale}
        meta = {'basis_id': self.basis_id, **self.metadata, **(metadata or {})}
        self.model_id = npz_io.save(path, KIND, VERSION, arrays, meta, compress=True)
        return self.model_id

    @classmethod
    def load(cls, path) -> 'ConstantModel':
        arrays, metadata, model_id = npz_io.load(path, KIND, (VERSION,), required=ARRAYS)
        dim, n, eta, cutoff = arrays['lattice']
        spec = LatticeSpec(int(dim), int(n), float(eta), float(cutoff))
        K = len(arrays['nodes'])
        r = arrays['W1_bar'].shape[1] if arrays['W1_bar'].ndim == 2 else -1
        if (arrays['W1_bar'].shape != (K, spec.dim) or arrays['W2_bar'].shape[:2] != (K, spec.dim)
                or r != spec.dim or np.any(np.diff(arrays['nodes']) <= 0)
                or (K and not 0 <= arrays['nodes'][0] <= arrays['nodes'][-1] < spec.n_nodes)):
            raise npz_io.FileFormatError(f'{path}: model arrays do not fit its lattice')
        return cls(spec, arrays['nodes'], arrays['W1_bar'], arrays['W2_bar'], arrays['C_r'], arrays['y_ref'],
                   arrays['x_center'], arrays['x_scale'], metadata.get('basis_id', ''), model_id, metadata)
