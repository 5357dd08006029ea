"""Elasticity of a tetrahedral mesh: internal forces, energy and tangent stiffness for any material law.

The internal force F(q) of the paper's FEM model (eq. 9) for large deformation. The mesh's elements
(linear or quadratic tetrahedra) are evaluated at their integration cells (`softfd_sim.elements`): at
each, F = sum_a x_a grad N_a^T; the element's material (`softfd_sim.materials`: stable Yeoh /
Neo-Hookean, optional tension-only fibres, or corotational linear) gives the first Piola stress P, and
the nodal forces are f_a = -sum_cells w P grad N_a (w the cell's weight: a linear tetrahedron's rest
volume). The tangent stiffness K = -df/dx is applied matrix-free (`stiffness_product`) with each cell's
clamped, positive semi-definite tangent from the last `forces` call, and assembled (`stiffness_matrix`)
for the solver's preconditioner. Ring springs on the chamber walls (`softfd_sim.rings`), where given,
are part of the same internal force, energy and tangent.

Forces and products run in compiled loops (`softfd_sim.kernels`, which says why); the material law is
written once, in `softfd_sim.materials`.

Units: positions m, forces N, moduli Pa, stiffness N/m, energy J. Arrays of node vectors are (N, 3);
element quantities carry a leading E axis, cell quantities a leading D axis (D = E for linear
tetrahedra, 4 E for quadratic ones).
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
import scipy.sparse as sp

from softfd_sim import kernels
from softfd_sim.elements import integration_cells
from softfd_sim.materials import N_STATE, Material, evaluate_elements, tangents
from softfd_sim.rings import Rings


def polar_rotation(F: np.ndarray) -> np.ndarray:
    """Rotation factor R of the polar decomposition F = R S, for (E, 3, 3) F (SVD, det R = +1)."""
    U, _, Vt = np.linalg.svd(F)
    R = U @ Vt
    flip = np.linalg.det(R) < 0          # inverted element: reflect the weakest direction
    if flip.any():
        U[flip, :, 2] *= -1
        R[flip] = U[flip] @ Vt[flip]
    return R


class Elasticity:
    """Internal elastic forces and tangent stiffness of a tetrahedral mesh.

    Parameters
    ----------
    rest : (N, 3) rest positions, m.
    tets : (E, 4) linear or (E, 10) quadratic tetrahedra (`softfd_sim.elements`), node indices,
        positively oriented.
    materials : one `Material`, or a sequence of them indexed by ``region``.
    region : (E,) int, each element's index into ``materials`` (default: all 0).
    fibre : (E, 3) unit fibre directions in the rest shape (zero rows: no fibres; default: none).
    rings : tension-only springs on mesh edges (`Rings`; default: none).
    """

    def __init__(self, rest: np.ndarray, tets: np.ndarray, materials: Material | Sequence[Material],
                 region: np.ndarray | None = None, fibre: np.ndarray | None = None, rings: Rings | None = None):
        self.rest = np.asarray(rest, float)
        self.tets = np.asarray(tets, np.int64)
        n_el = len(self.tets)
        self.materials = (materials,) if isinstance(materials, Material) else tuple(materials)
        self.region = np.zeros(n_el, np.int64) if region is None else np.asarray(region, np.int64)
        if self.region.shape != (n_el,) or self.region.min() < 0 or self.region.max() >= len(self.materials):
            raise ValueError(f'region must be (E,) = ({n_el},) indices into {len(self.materials)} materials')
        fibre = np.zeros((n_el, 3)) if fibre is None else np.asarray(fibre, float)
        norms = np.linalg.norm(fibre, axis=-1)
        if fibre.shape != (n_el, 3) or not np.all((norms == 0) | (np.abs(norms - 1) < 1e-9)):
            raise ValueError(f'fibre must be (E, 3) = ({n_el}, 3) unit vectors or zero rows')
        cells, grads, weights, owner = integration_cells(self.rest, self.tets)
        self.volume = np.bincount(owner, weights, minlength=n_el)      # (E,) rest volumes
        self.use_cells(cells, grads, weights, self.region[owner], fibre[owner])
        self._node_quats = np.tile([1.0, 0.0, 0.0, 0.0], (len(self.rest), 1))
        self.inverted = 0
        self.last_energy = 0.0
        self.evaluations = 0            # `forces` calls: tells a cached force whether the state is still its own
        self.rings = rings
        self.forces(self.rest)

    def use_cells(self, cells: np.ndarray, grads: np.ndarray, weights: np.ndarray, cell_region: np.ndarray,
                  cell_fibre: np.ndarray | None = None) -> None:
        """Evaluate the elasticity at these integration cells (`softfd_sim.elements`; another rule, e.g. a
        smoothed strain, for a study: bench/element_study.py): nodes (D, k), shape-function gradients
        (D, k, 3) 1/m, weights (D,) m^3, each cell's index into ``materials`` (D,) and fibre directions
        (D, 3) (default: none). The rotations and tangent states start again; the next `forces` call
        fills them."""
        self.cells, self.grads = np.ascontiguousarray(cells, np.int64), np.ascontiguousarray(grads, float)
        self.weights = np.asarray(weights, float)
        self.params = np.stack([m.params() for m in self.materials])[np.asarray(cell_region, np.int64)]
        n_cells = len(self.cells)
        self.fibre = np.zeros((n_cells, 3)) if cell_fibre is None else np.ascontiguousarray(cell_fibre, float)
        # each cell's rotation and tangent state at the last `forces` call, and the quaternions (warm start)
        self.R = np.tile(np.eye(3), (n_cells, 1, 1))
        self.state = np.empty((n_cells, N_STATE))
        self._warm = False              # state holds a previous response (its eigenvectors start the next)
        self._quats = np.tile([1.0, 0.0, 0.0, 0.0], (n_cells, 1))
        self.J = np.ones(n_cells)       # det F of each cell at the last `forces`

    def deformation_gradient(self, x: np.ndarray) -> np.ndarray:
        """F = sum_a x_a grad N_a^T at each cell, (D, 3, 3)."""
        p = np.asarray(x, float)[self.cells]
        return np.einsum('dai,daj->dij', p[:, 1:] - p[:, :1], self.grads[:, 1:])

    def energy(self, x: np.ndarray) -> float:
        """Elastic strain energy at x (N, 3), J: sum_cells w W(F) and the rings' (leaves the last `forces`
        state alone)."""
        W, _, _ = evaluate_elements(self.params, np.ascontiguousarray(self.deformation_gradient(x)), self.fibre)
        return float(self.weights @ W) + (0.0 if self.rings is None else self.rings.energy(x))

    def forces(self, x: np.ndarray) -> np.ndarray:
        """Internal elastic forces (N, 3), N, at configuration x (N, 3).

        Also updates what `stiffness_product` uses: the cells' rotations `R` (warm-started from the
        previous call) and tangent states; `J`, each cell's det F; `inverted`, the number of
        cells with det F <= 0 (elements, for linear tetrahedra); and `last_energy`, the elastic energy at x, J.
        """
        self.evaluations += 1
        f = np.empty_like(self.rest)
        self.last_energy = kernels.element_forces(
            np.ascontiguousarray(x, float), self.cells, self.grads, self.weights, self.params,
            self.fibre, self._quats, self.R, self.state, self._warm, self.J, f, numba.get_num_threads())
        self.inverted = int(np.count_nonzero(self.J <= 0.0))
        self._warm = True
        if self.rings is not None:
            self.last_energy += self.rings.forces(x, f)
        return f

    def tangent_state(self) -> tuple:
        """A copy of the tangents the last `forces` left (the cells' states, the rings' blocks), for
        `stiffness_product` and `stiffness_matrix` after later `forces` calls."""
        return self.state.copy(), None if self.rings is None else self.rings.blocks.copy()

    def stiffness_product(self, dx: np.ndarray, state: tuple | None = None) -> np.ndarray:
        """K dx (N, 3), N, for node displacements dx (N, 3), with the tangents of the last `forces`
        (or of ``state``, a `tangent_state` kept from an earlier one)."""
        cell_states, blocks = (self.state, None) if state is None else state
        out = np.empty_like(self.rest)
        dx = np.ascontiguousarray(dx, float)
        kernels.element_product(dx, self.cells, self.grads, self.weights, self.fibre, cell_states, out,
                                numba.get_num_threads())
        if self.rings is not None:
            self.rings.product(dx, out, blocks)
        return out

    def node_rotations(self) -> np.ndarray:
        """Per-node rotations (N, 3, 3): the polar rotation of the weighted rotations of the cells at the node."""
        out = np.empty((len(self.rest), 3, 3))
        kernels.node_rotations(self.cells, self.weights, self.R, self._node_quats, out, numba.get_num_threads())
        return out

    def cell_stiffness(self, state: np.ndarray | None = None) -> np.ndarray:
        """Cell tangent stiffness K_c[a i, b j] = w T_ikjl g_ak g_bl, (D, 3k, 3k), node-major (a, i);
        ``state``: tangent states (D, N_STATE) (default: those of the rest shape)."""
        if state is None:
            _, _, state = evaluate_elements(self.params, np.ascontiguousarray(self.deformation_gradient(self.rest)),
                                            self.fibre)
        T = tangents(np.ascontiguousarray(state), self.fibre)
        K = np.einsum('e,eikjl,eak,ebl->eaibj', self.weights, T, self.grads, self.grads, optimize=True)
        return K.reshape(len(self.cells), 3 * self.cells.shape[1], 3 * self.cells.shape[1])

    def stiffness_matrix(self, state: tuple | None = None) -> sp.csr_matrix:
        """Assembled K (3N, 3N), N/m, DOF order (node, axis), at ``state`` (a `tangent_state`; default: the
        rest shape, where the rings count as taut)."""
        cell_states, blocks = (None, None) if state is None else state
        K = self.cell_stiffness(cell_states)
        k = K.shape[1]
        dof = (3 * self.cells[:, :, None] + np.arange(3)).reshape(-1, k)
        rows = np.repeat(dof, k, axis=1).ravel()
        cols = np.tile(dof, (1, k)).ravel()
        n = 3 * len(self.rest)
        matrix = sp.csr_matrix((K.reshape(-1), (rows, cols)), shape=(n, n))
        if self.rings is not None:
            matrix = matrix + self.rings.matrix(self.rings.rest_blocks if blocks is None else blocks)
        return matrix
