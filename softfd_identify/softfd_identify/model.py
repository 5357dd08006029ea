"""The constant RBF model of eq. (16), f_r(x) ~ W1_bar^T S(x), g_r(x) ~ W2_bar^T S(x), and its file.

With the affine regressors (`softfd_identify.identifier`, ``affine``) the model is
f_r(x) ~ W1_bar^T S(z) + A1_bar^T [z; 1] and g_r(x) ~ W2_bar^T S(z) + A2_bar^T [z; 1] (entrywise, as W2),
z = (x - x_center) / x_scale; without them A1_bar, A2_bar have no rows (the paper's model).

A model file (kind ``model``, docs/file_formats.md) holds the constant
weights of only the nodes training reached (the rest are zero), in single
precision (the weights are known to far fewer digits than that), compressed;
the lattice specification; and what is needed to use it on the robot: the
POD basis's C_r, y_ref, x_center, x_scale and basis id; and, from version 3, the model's coverage
(`softfd_identify.coverage`: the learning exponents of the nodes training reached, the command-driven state
predictor and the commands' history the training saw), so that a monitor knows where the model can judge. Its metadata names the plant it was trained
on (``plant``) and the input envelope of its training tasks (``input_envelope``) when the trainer was told
them. Its content hash is the ``model_id`` the monitor reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softfd_identify.coverage import Coverage
from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice
from softfd_sim import npz_io

KIND, VERSION = 'model', 4       # 2: the affine rows A1_bar, A2_bar (a version-1 file has none); 3: the coverage;
                                 # 4: the coverage's air estimate (coverage_air)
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
    A1_bar: np.ndarray | None = None     # (r + 1, r) or (0, r): the affine regressors' f weights
    A2_bar: np.ndarray | None = None     # (r + 1, r, m) or (0, r, m)
    coverage: Coverage | None = None     # where the model can judge (None: a file before version 3)

    def __post_init__(self):
        self._lattice = RBFLattice(self.spec)
        # lattice index -> row of the stored weights (-1: a node training never reached, weights zero)
        self._row_of = np.full(self.spec.n_nodes, -1, np.int32)
        self._row_of[self.nodes] = np.arange(len(self.nodes), dtype=np.int32)
        r, m = self.W1_bar.shape[1], self.W2_bar.shape[2]
        self._W2_rows = self.W2_bar.reshape(len(self.W2_bar), r * m)        # (K, r m) view: one row a node
        if self.A1_bar is None:
            self.A1_bar, self.A2_bar = np.zeros((0, r), np.float32), np.zeros((0, r, m), np.float32)
        if (self.A1_bar.shape not in ((0, r), (r + 1, r))
                or self.A2_bar.shape != (len(self.A1_bar), r, m)):
            raise ValueError(f'affine weights must be (r + 1, r) and (r + 1, r, m) or empty; got '
                             f'{self.A1_bar.shape}, {self.A2_bar.shape} for r = {r}, m = {m}')

    @classmethod
    def from_weights(cls, spec: LatticeSpec, W1_bar: np.ndarray, W2_bar: np.ndarray, reached: np.ndarray,
                     basis, metadata: dict | None = None, A1_bar: np.ndarray | None = None,
                     A2_bar: np.ndarray | None = None) -> 'ConstantModel':
        """From full (N, r), (N, r, m) averaged weights, keeping the ``reached`` nodes, and the affine rows
        (or None); ``basis`` a PODBasis."""
        nodes = np.flatnonzero(reached)
        f32 = (lambda a: None if a is None else np.asarray(a, np.float32))
        return cls(spec, nodes, W1_bar[nodes].astype(np.float32), W2_bar[nodes].astype(np.float32),
                   basis.C_r, basis.y_ref, basis.x_center, basis.x_scale, basis.basis_id,
                   metadata=dict(metadata or {}), A1_bar=f32(A1_bar), A2_bar=f32(A2_bar))

    @classmethod
    def from_identifier(cls, identifier, basis, metadata: dict | None = None) -> 'ConstantModel':
        """The constant weights of an `RBFIdentifier`'s averaging window (eq. 16), on ``basis``."""
        W1_bar, W2_bar, A1_bar, A2_bar = identifier.constant_weights()
        return cls.from_weights(identifier.lattice.spec, W1_bar, W2_bar, identifier.reached, basis, metadata,
                                A1_bar, A2_bar)

    @property
    def r(self) -> int:
        return self.W1_bar.shape[1]

    @property
    def m(self) -> int:
        return self.W2_bar.shape[2]

    def f_g(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(f_r(x) (r,), g_r(x) (r, m)) of the constant model at a reduced state x (r,)."""
        z = (np.asarray(x, float) - self.x_center) / self.x_scale
        f, g = np.zeros(self.r), np.zeros((self.r, self.m))
        self._lattice.weighted_sum(z, self._row_of, self.W1_bar, self._W2_rows, f, g.reshape(-1))
        if len(self.A1_bar):
            phi = np.append(z, 1.0)
            f, g = f + phi @ self.A1_bar, g + np.einsum('k,krm->rm', phi, self.A2_bar)
        return f, g

    def save(self, path, metadata: dict | None = None) -> str:
        lattice = np.array([self.spec.dim, self.spec.n_per_dim, self.spec.eta, self.spec.cutoff])
        arrays = {'nodes': self.nodes, 'W1_bar': self.W1_bar, 'W2_bar': self.W2_bar, 'lattice': lattice,
                  'C_r': self.C_r, 'y_ref': self.y_ref, 'x_center': self.x_center, 'x_scale': self.x_scale,
                  'A1_bar': self.A1_bar, 'A2_bar': self.A2_bar,
                  **(self.coverage.arrays() if self.coverage is not None else {})}
        meta = {'basis_id': self.basis_id, **self.metadata, **(metadata or {})}
        self.model_id = npz_io.save(path, KIND, VERSION, arrays, meta, compress=True)
        return self.model_id

    @classmethod
    def load(cls, path) -> 'ConstantModel':
        arrays, metadata, model_id = npz_io.load(path, KIND, (1, 2, 3, VERSION), required=ARRAYS)
        dim, n, eta, cutoff = arrays['lattice']
        spec = LatticeSpec(int(dim), int(n), float(eta), float(cutoff))
        K = len(arrays['nodes'])
        r = arrays['W1_bar'].shape[1] if arrays['W1_bar'].ndim == 2 else -1
        if (arrays['W1_bar'].shape != (K, spec.dim) or arrays['W2_bar'].shape[:2] != (K, spec.dim)
                or r != spec.dim or np.any(np.diff(arrays['nodes']) <= 0)
                or (K and not 0 <= arrays['nodes'][0] <= arrays['nodes'][-1] < spec.n_nodes)):
            raise npz_io.FileFormatError(f'{path}: model arrays do not fit its lattice')
        try:
            coverage = Coverage.from_arrays(arrays, spec, arrays['x_center'], arrays['x_scale'])
            return cls(spec, arrays['nodes'], arrays['W1_bar'], arrays['W2_bar'], arrays['C_r'], arrays['y_ref'],
                       arrays['x_center'], arrays['x_scale'], metadata.get('basis_id', ''), model_id, metadata,
                       arrays.get('A1_bar'), arrays.get('A2_bar'), coverage)
        except ValueError as exc:
            raise npz_io.FileFormatError(f'{path}: {exc}') from None
