"""Elasticity of a tetrahedral mesh: internal forces, energy and tangent stiffness for any material law.

The internal force F(q) of the paper's FEM model (eq. 9) for large deformation. Each linear
tetrahedron has the constant deformation gradient F_e = D_s D_m^-1 (D_s, D_m: current and rest edge
matrices); its material (`softfd_sim.materials`: stable Yeoh / Neo-Hookean, optional tension-only
fibres, or corotational linear) gives the first Piola stress P_e, and the nodal forces are
f_a = -V_e P_e grad N_a (V_e rest volume, N_a the linear shape functions). The tangent stiffness
K = -df/dx is applied matrix-free (`stiffness_product`) with each element's clamped, positive
semi-definite tangent from the last `forces` call, and assembled (`stiffness_matrix`) for the
solver's preconditioner. Ring springs on the chamber walls (`softfd_sim.rings`), where given, are part
of the same internal force, energy and tangent.

Forces and products run in compiled loops (`softfd_sim.kernels`, which says why); the material law is
written once, in `softfd_sim.materials`.

Units: positions m, forces N, moduli Pa, stiffness N/m, energy J. Arrays of node vectors are (N, 3);
element quantities carry a leading E axis.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
import scipy.sparse as sp

from softfd_sim import kernels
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
    tets : (E, 4) node indices, positively oriented.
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
        self.params = np.stack([m.params() for m in self.materials])[self.region]
        self.fibre = np.zeros((n_el, 3)) if fibre is None else np.ascontiguousarray(fibre, float)
        norms = np.linalg.norm(self.fibre, axis=1)
        if self.fibre.shape != (n_el, 3) or not np.all((norms == 0) | (np.abs(norms - 1) < 1e-9)):
            raise ValueError(f'fibre must be (E, 3) = ({n_el}, 3) unit vectors or zero rows')
        Dm = self._edges(self.rest)
        self.volume = np.linalg.det(Dm) / 6.0
        if np.any(self.volume <= 0):
            raise ValueError(f'{np.sum(self.volume <= 0)} inverted or degenerate elements in the rest mesh')
        self.Dm_inv = np.linalg.inv(Dm)
        # shape-function gradients (E, 4, 3): rows 1..3 are the rows of Dm^-1, row 0 their negative sum
        g = self.Dm_inv
        self.grad_N = np.concatenate([-g.sum(axis=1, keepdims=True), g], axis=1)
        # element rotations and tangent states of the last `forces` call, and the quaternions (warm start)
        self.R = np.tile(np.eye(3), (n_el, 1, 1))
        self.state = np.empty((n_el, N_STATE))
        self._warm = False              # state holds a previous response (its eigenvectors start the next)
        self._quats = np.tile([1.0, 0.0, 0.0, 0.0], (n_el, 1))
        self._node_quats = np.tile([1.0, 0.0, 0.0, 0.0], (len(self.rest), 1))
        self.J = np.ones(n_el)          # det F of each element at the last `forces`
        self.inverted = 0
        self.last_energy = 0.0
        self.evaluations = 0            # `forces` calls: tells a cached force whether the state is still its own
        self.rings = rings
        self.forces(self.rest)

    def _edges(self, x: np.ndarray) -> np.ndarray:
        """Edge matrices (E, 3, 3) with columns x1 - x0, x2 - x0, x3 - x0."""
        p = x[self.tets]
        return np.transpose(p[:, 1:] - p[:, :1], (0, 2, 1))

    def deformation_gradient(self, x: np.ndarray) -> np.ndarray:
        """F_e = D_s D_m^-1, (E, 3, 3)."""
        return self._edges(x) @ self.Dm_inv

    def energy(self, x: np.ndarray) -> float:
        """Elastic strain energy at x (N, 3), J: sum_e V_e W(F_e) and the rings' (leaves the last `forces`
        state alone)."""
        W, _, _ = evaluate_elements(self.params, np.ascontiguousarray(self.deformation_gradient(x)), self.fibre)
        return float(self.volume @ W) + (0.0 if self.rings is None else self.rings.energy(x))

    def forces(self, x: np.ndarray) -> np.ndarray:
        """Internal elastic forces (N, 3), N, at configuration x (N, 3).

        Also updates what `stiffness_product` uses: the element rotations `R` (warm-started from the
        previous call) and tangent states; `J`, each element's det F; `inverted`, the number of
        elements with det F <= 0; and `last_energy`, the elastic energy at x, J.
        """
        self.evaluations += 1
        f = np.empty_like(self.rest)
        self.last_energy = kernels.element_forces(
            np.ascontiguousarray(x, float), self.tets, self.Dm_inv, self.grad_N, self.volume, self.params,
            self.fibre, self._quats, self.R, self.state, self._warm, self.J, f, numba.get_num_threads())
        self.inverted = int(np.count_nonzero(self.J <= 0.0))
        self._warm = True
        if self.rings is not None:
            self.last_energy += self.rings.forces(x, f)
        return f

    def tangent_state(self) -> tuple:
        """A copy of the tangents the last `forces` left (the elements' states, the rings' blocks), for
        `stiffness_product` and `stiffness_matrix` after later `forces` calls."""
        return self.state.copy(), None if self.rings is None else self.rings.blocks.copy()

    def stiffness_product(self, dx: np.ndarray, state: tuple | None = None) -> np.ndarray:
        """K dx (N, 3), N, for node displacements dx (N, 3), with the tangents of the last `forces`
        (or of ``state``, a `tangent_state` kept from an earlier one)."""
        elements, blocks = (self.state, None) if state is None else state
        out = np.empty_like(self.rest)
        dx = np.ascontiguousarray(dx, float)
        kernels.element_product(dx, self.tets, self.Dm_inv, self.grad_N, self.volume, self.fibre, elements, out,
                                numba.get_num_threads())
        if self.rings is not None:
            self.rings.product(dx, out, blocks)
        return out

    def node_rotations(self) -> np.ndarray:
        """Per-node rotations (N, 3, 3): the polar rotation of the volume-weighted element rotations."""
        out = np.empty((len(self.rest), 3, 3))
        kernels.node_rotations(self.tets, self.volume, self.R, self._node_quats, out, numba.get_num_threads())
        return out

    def element_stiffness(self, state: np.ndarray | None = None) -> np.ndarray:
        """Element tangent stiffness K_e[a i, b j] = V T_ikjl g_ak g_bl, (E, 12, 12), node-major (a, i);
        ``state``: tangent states (E, N_STATE) (default: those of the rest shape)."""
        if state is None:
            _, _, state = evaluate_elements(self.params, np.ascontiguousarray(self.deformation_gradient(self.rest)),
                                            self.fibre)
        T = tangents(np.ascontiguousarray(state), self.fibre)
        K = np.einsum('e,eikjl,eak,ebl->eaibj', self.volume, T, self.grad_N, self.grad_N, optimize=True)
        return K.reshape(len(self.tets), 12, 12)

    def stiffness_matrix(self, state: tuple | None = None) -> sp.csr_matrix:
        """Assembled K (3N, 3N), N/m, DOF order (node, axis), at ``state`` (a `tangent_state`; default: the
        rest shape, where the rings count as taut)."""
        elements, blocks = (None, None) if state is None else state
        K = self.element_stiffness(elements)
        dof = (3 * self.tets[:, :, None] + np.arange(3)).reshape(-1, 12)
        rows = np.repeat(dof, 12, axis=1).ravel()
        cols = np.tile(dof, (1, 12)).ravel()
        n = 3 * len(self.rest)
        matrix = sp.csr_matrix((K.reshape(-1), (rows, cols)), shape=(n, n))
        if self.rings is not None:
            matrix = matrix + self.rings.matrix(self.rings.rest_blocks if blocks is None else blocks)
        return matrix
