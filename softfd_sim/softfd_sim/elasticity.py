"""Corotational linear elasticity on linear tetrahedra: internal forces and stiffness.

The internal force F(q) of the paper's FEM model (eq. 9) for large
deformation. Each element's deformation gradient F_e = D_s D_m^-1 (D_s, D_m:
current and rest edge matrices) is split by polar decomposition F_e = R_e S_e;
Hooke's law acts on the small strain of the unrotated part,

    eps = sym(R_e^T F_e) - I,   sigma = lambda tr(eps) I + 2 mu eps,

and the first Piola stress P_e = R_e sigma gives the nodal forces
f_a = -V_e P_e grad N_a (V_e rest volume, N_a the linear shape functions).
This is the corotational formulation of SOFA's TetrahedronFEMForceField
(method "polar"; Felippa's and Mueller's corotational FEM): exact rigid-body
invariance, linear material response. The stiffness used by the implicit
integrator is the corotated K_R = R K_0 R^T (rotation held fixed, as SOFA),
available as a matrix-free product and as an assembled sparse matrix.

Forces and stiffness products run in compiled loops (`softfd_sim.kernels`,
which says why); the strain, energy and assembled matrices here are numpy and
serve the tests as an independent reference.

Units: positions m, forces N, moduli Pa, stiffness N/m. Arrays of node
vectors are (N, 3); element quantities carry a leading E axis.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from softfd_sim import kernels


def lame_parameters(young: np.ndarray, poisson: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lame's (lambda, mu), Pa, from Young's modulus (Pa) and Poisson's ratio."""
    young, poisson = np.asarray(young, float), np.asarray(poisson, float)
    if np.any(young <= 0) or np.any((poisson <= -1) | (poisson >= 0.5)):
        raise ValueError('need Young modulus > 0 and -1 < Poisson ratio < 0.5')
    lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
    mu = young / (2 * (1 + poisson))
    return lam, mu


def polar_rotation(F: np.ndarray) -> np.ndarray:
    """Rotation factor R of the polar decomposition F = R S, for (E, 3, 3) F (SVD, det R = +1)."""
    U, _, Vt = np.linalg.svd(F)
    R = U @ Vt
    flip = np.linalg.det(R) < 0          # inverted element: reflect the weakest direction
    if flip.any():
        U[flip, :, 2] *= -1
        R[flip] = U[flip] @ Vt[flip]
    return R


class CorotationalElasticity:
    """Internal elastic forces and corotated stiffness of a tetrahedral mesh.

    Parameters
    ----------
    rest : (N, 3) rest positions, m.
    tets : (E, 4) node indices, positively oriented.
    young, poisson : (E,) or scalar, Young's modulus (Pa) and Poisson's ratio per element.
    """

    def __init__(self, rest: np.ndarray, tets: np.ndarray, young, poisson):
        self.rest = np.asarray(rest, float)
        self.tets = np.asarray(tets, np.int64)
        n_el = len(self.tets)
        lam, mu = lame_parameters(np.broadcast_to(young, n_el), np.broadcast_to(poisson, n_el))
        self.lam, self.mu = lam, mu
        Dm = self._edges(self.rest)
        self.volume = np.linalg.det(Dm) / 6.0
        if np.any(self.volume <= 0):
            raise ValueError(f'{np.sum(self.volume <= 0)} inverted or degenerate elements in the rest mesh')
        self.Dm_inv = np.linalg.inv(Dm)
        # shape-function gradients (E, 4, 3): rows 1..3 are the rows of Dm^-1, row 0 their negative sum
        g = self.Dm_inv
        self.grad_N = np.concatenate([-g.sum(axis=1, keepdims=True), g], axis=1)
        self._K0 = None
        # element rotations of the last `forces` call, and their quaternions (warm start)
        self.R = np.tile(np.eye(3), (n_el, 1, 1))
        self._quats = np.tile([1.0, 0.0, 0.0, 0.0], (n_el, 1))
        self._node_quats = np.tile([1.0, 0.0, 0.0, 0.0], (len(self.rest), 1))
        self.inverted = 0

    def _edges(self, x: np.ndarray) -> np.ndarray:
        """Edge matrices (E, 3, 3) with columns x1 - x0, x2 - x0, x3 - x0."""
        p = x[self.tets]
        return np.transpose(p[:, 1:] - p[:, :1], (0, 2, 1))

    def deformation_gradient(self, x: np.ndarray) -> np.ndarray:
        """F_e = D_s D_m^-1, (E, 3, 3)."""
        return self._edges(x) @ self.Dm_inv

    def strain(self, x: np.ndarray) -> np.ndarray:
        """Corotated small strain sym(R^T F) - I per element, (E, 3, 3), R the polar rotation of F."""
        F = self.deformation_gradient(x)
        A = np.transpose(polar_rotation(F), (0, 2, 1)) @ F
        return 0.5 * (A + np.transpose(A, (0, 2, 1))) - np.eye(3)

    def energy(self, x: np.ndarray) -> float:
        """Elastic strain energy, J: sum_e V_e (mu eps:eps + lambda/2 tr(eps)^2)."""
        eps = self.strain(x)
        tr = np.trace(eps, axis1=1, axis2=2)
        density = self.mu * np.einsum('eij,eij->e', eps, eps) + 0.5 * self.lam * tr**2
        return float(self.volume @ density)

    def forces(self, x: np.ndarray) -> np.ndarray:
        """Internal elastic forces (N, 3), N, at configuration x (N, 3).

        Also updates the element rotations `R` to those of x (warm-started
        from the previous call), which `stiffness_product` then uses, and
        `inverted`, the number of elements with det F <= 0.
        """
        f = np.empty_like(self.rest)
        self.inverted = kernels.corotational_forces(np.ascontiguousarray(x, float), self.tets, self.Dm_inv, self.grad_N,
                                    self.volume, self.lam, self.mu, self._quats, self.R, f,
                                                    numba.get_num_threads())
        return f

    def stiffness_product(self, dx: np.ndarray) -> np.ndarray:
        """K_R dx (N, 3), N, for node displacements dx (N, 3), at the rotations of the last `forces`."""
        out = np.empty_like(self.rest)
        kernels.corotational_product(np.ascontiguousarray(dx, float), self.tets, self.Dm_inv, self.grad_N,
                                     self.volume, self.lam, self.mu, self.R, out, numba.get_num_threads())
        return out

    def node_rotations(self) -> np.ndarray:
        """Per-node rotations (N, 3, 3): the polar rotation of the volume-weighted element rotations."""
        out = np.empty((len(self.rest), 3, 3))
        kernels.node_rotations(self.tets, self.volume, self.R, self._node_quats, out, numba.get_num_threads())
        return out

    def element_stiffness(self) -> np.ndarray:
        """Rest-frame element stiffness K_e = V B^T C B, (E, 12, 12), node-major (a, i)."""
        n_el = len(self.tets)
        K = np.empty((n_el, 4, 3, 4, 3))
        eye = np.eye(3)
        g = self.grad_N                      # (E, 4, 3)
        # K[a i, b j] = V (lam g_ai g_bj + mu (g_aj g_bi + delta_ij g_a . g_b))
        gg = np.einsum('eak,ebk->eab', g, g)
        K = self.volume[:, None, None, None, None] * (
            self.lam[:, None, None, None, None] * np.einsum('eai,ebj->eaibj', g, g)
            + self.mu[:, None, None, None, None] * (np.einsum('eaj,ebi->eaibj', g, g)
                                                     + gg[:, :, None, :, None] * eye[None, None, :, None, :]))
        return K.reshape(n_el, 12, 12)

    def stiffness_matrix(self, R: np.ndarray | None = None) -> sp.csr_matrix:
        """Assembled K_R (3N, 3N), N/m, DOF order (node, axis); R = None gives K_0."""
        if self._K0 is None:
            self._K0 = self.element_stiffness().reshape(-1, 4, 3, 4, 3)
        K = self._K0
        if R is not None:
            K = np.einsum('eik,eakbl,ejl->eaibj', R, K, R, optimize=True)
        dof = (3 * self.tets[:, :, None] + np.arange(3)).reshape(-1, 12)
        rows = np.repeat(dof, 12, axis=1).ravel()
        cols = np.tile(dof, (1, 12)).ravel()
        n = 3 * len(self.rest)
        return sp.csr_matrix((K.reshape(-1), (rows, cols)), shape=(n, n))
