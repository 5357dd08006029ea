"""Tension-only ring springs: the hoop reinforcement of the chamber walls (issue #14 item 2).

A fibre-reinforced pneumatic actuator has a thread wound around each chamber: nearly inextensible along
the hoop, limp in compression and axially, so inflation lengthens the chamber instead of ballooning it.
Here each chamber's lateral wall carries, at every level of the mesh, a ring of springs on its hoop
edges (`softfd_sim.mesh.hoop_edges`). The reinforcement is given as a line stiffness K (N/m: hoop
tension per unit chamber length per unit hoop strain, E_f t_f of a fibre layer of modulus E_f and
thickness t_f); the spring on edge e of rest length L_e, standing for a length w_e of chamber, gets
k_e = K w_e / L_e, so that a ring stretched uniformly by lambda carries the tension K w_e (lambda - 1)
whatever the mesh.

Spring e between nodes i and j, l = |x_j - x_i|, unit direction d = (x_j - x_i) / l:

    E_e = k_e / 2 (l - L_e)^2 where taut (l > L_e), else 0;    f_i = k_e (l - L_e) d = -f_j;
    K_e = k_e [d d^T + (1 - L_e / l) (I - d d^T)]   (the 3x3 block; +K_e on ii, jj, -K_e on ij, ji),

positive semi-definite where taut and zero where slack, like the element tangents
(`softfd_sim.materials`), so the solver's systems stay positive definite.

Why rings and not a fibre term in the continuum (`softfd_sim.materials` has one): with linear
tetrahedra a stiff direction constraint in every element locks, as near incompressibility does. On the
trunk's meshes (one or two elements through the 6 mm wall) a continuum hoop layer gave a full-inflation
rise of 57 mm on the default mesh against 103 mm on the paper-size mesh (-44 %); the rings, which
constrain only the chamber surface's hoop edges and leave the elements free, give 48 mm against 58 mm
(-18 %, the rest the elements' own stiffness near incompressibility: softfd_sim/README.md, BENCHMARKS.md).

At the rest shape (l = L_e) the tangent used is the taut one, k_e d d^T (`rest_blocks`): a preconditioner
factorised there then already sees the rings that inflation pulls taut.

Units: SI. Node arrays (N, 3).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


class Rings:
    """Tension-only springs on mesh edges.

    Parameters
    ----------
    rest : (N, 3) rest positions, m.
    edges : (K, 2) node indices.
    stiffness : (K,) spring constants k_e, N/m (``from_line_stiffness`` for rings of line stiffness K).
    """

    def __init__(self, rest: np.ndarray, edges: np.ndarray, stiffness: np.ndarray):
        self.edges = np.asarray(edges, np.int64).reshape(-1, 2)
        self.k = np.asarray(stiffness, float).reshape(-1)
        self.n = len(rest)
        if len(self.k) != len(self.edges) or np.any(self.k < 0) or not np.all(np.isfinite(self.k)):
            raise ValueError(f'need one finite stiffness >= 0 per edge: {len(self.k)} for {len(self.edges)} edges')
        if len(self.edges) and (self.edges.min() < 0 or self.edges.max() >= self.n):
            raise ValueError(f'edge node indices must be in [0, {self.n})')
        K = len(self.edges)
        # incidence (K, N): (D x)_e = x_j - x_i, the edge vector; forces and products scatter through its transpose
        self._D = sp.csr_matrix((np.r_[np.ones(K), -np.ones(K)], (np.r_[np.arange(K), np.arange(K)],
                                np.r_[self.edges[:, 1], self.edges[:, 0]])), shape=(K, self.n))
        self._DT = self._D.T.tocsr()               # (its CSR transpose: 3x faster products than D.T's CSC)
        edge = self._D @ np.asarray(rest, float)
        self.rest_length = np.linalg.norm(edge, axis=1)
        if np.any(self.rest_length <= 0):
            raise ValueError('ring edges of zero rest length')
        d = edge / self.rest_length[:, None]
        # the tangent at rest length, taut: what a preconditioner factorised at the rest shape should see
        self.rest_blocks = self.k[:, None, None] * d[:, :, None] * d[:, None, :]
        self.blocks = self.rest_blocks.copy()      # tangent blocks (K, 3, 3) of the last `forces`, N/m

    @classmethod
    def from_line_stiffness(cls, rest: np.ndarray, edges: np.ndarray, extent: np.ndarray,
                            line_stiffness: float) -> 'Rings':
        """Rings of line stiffness K (N/m) on ``edges`` (K, 2), edge e standing for ``extent[e]`` (m) of
        chamber (`softfd_sim.mesh.hoop_edges`): k_e = K w_e / L_e (module docstring)."""
        if not (line_stiffness >= 0 and np.isfinite(line_stiffness)):
            raise ValueError(f'ring line stiffness must be finite and >= 0, got {line_stiffness}')
        rest = np.asarray(rest, float)
        edges = np.asarray(edges, np.int64).reshape(-1, 2)
        length = np.linalg.norm(rest[edges[:, 1]] - rest[edges[:, 0]], axis=1)
        return cls(rest, edges, line_stiffness * np.asarray(extent, float) / length)

    def _lengths(self, x):
        d = self._D @ x
        length = np.linalg.norm(d, axis=1)
        return d / length[:, None], length

    def energy(self, x: np.ndarray) -> float:
        """The springs' energy at positions x (N, 3), J."""
        return float(0.5 * np.sum(self.k * np.maximum(self._lengths(x)[1] - self.rest_length, 0.0) ** 2))

    def edge_vectors(self, x: np.ndarray) -> np.ndarray:
        """x_j - x_i for every spring, (K, ...), of a node array x (N, ...) (positions, or modes (N, 3, r))."""
        x = np.asarray(x, float)
        return (self._D @ x.reshape(self.n, -1)).reshape((len(self.edges),) + x.shape[1:])

    def forces(self, x: np.ndarray, out: np.ndarray) -> float:
        """Add the springs' forces at positions x (N, 3) into ``out`` (N, 3), N; keep their tangent
        blocks for `product`. Returns their energy, J."""
        tension, self.blocks, energy = self.edge_forces(self._D @ x)
        out -= self._DT @ tension
        return energy

    def edge_forces(self, edge: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """The law on edge vectors x_j - x_i (K, 3), m: the tensions k_e (l - L_e)^+ d (K, 3), N (the force on
        node i; node j gets its negative), the tangent blocks (K, 3, 3), N/m, and the energy, J."""
        length = np.linalg.norm(edge, axis=1)
        d = edge / length[:, None]
        stretch = np.maximum(length - self.rest_length, 0.0)
        k = self.k * (length > self.rest_length)                  # taut springs only
        ratio = 1.0 - self.rest_length / length
        blocks = (k * (1.0 - ratio))[:, None, None] * d[:, :, None] * d[:, None, :]   # k [(L/l) d d^T
        blocks[:, [0, 1, 2], [0, 1, 2]] += (k * ratio)[:, None]                       #    + (1 - L/l) I]
        return (self.k * stretch)[:, None] * d, blocks, float(0.5 * np.sum(self.k * stretch ** 2))

    def product(self, dx: np.ndarray, out: np.ndarray, blocks: np.ndarray | None = None) -> None:
        """Add K dx (N, 3), N, for node displacements dx (N, 3), into ``out``, with the tangent blocks of the
        last `forces` (or ``blocks``)."""
        blocks = self.blocks if blocks is None else blocks
        out += self._DT @ np.einsum('eij,ej->ei', blocks, self._D @ dx)

    def matrix(self, blocks: np.ndarray | None = None) -> sp.csr_matrix:
        """The springs' stiffness D^T blockdiag(K_e) D (3N, 3N), N/m, DOF order (node, axis), from ``blocks``
        (default: the last `forces`')."""
        blocks = self.blocks if blocks is None else blocks
        K = len(self.edges)
        D3 = sp.kron(self._D, sp.eye(3), format='csr')
        B = sp.bsr_matrix((blocks, np.arange(K), np.arange(K + 1)), shape=(3 * K, 3 * K))
        return (D3.T @ B @ D3).tocsr()
