"""Tetrahedral elements as integration cells: where the FEM's internal force (eq. 9) is evaluated.

A cell is one integration point of one element: the element's k nodes, the gradients of their shape
functions there, grad N_a (k, 3) in 1/m, and the weight w (m^3) the point stands for, so that at positions
x the deformation gradient is F = sum_a x_a grad N_a^T and the element's energy sum_cells w W(F)
(`softfd_sim.kernels` runs the loops over cells).

- The linear tetrahedron (4 nodes, ``tets`` (E, 4)): one cell per element, F constant, w its volume.
- The quadratic tetrahedron (10 nodes, ``tets`` (E, 10): the 4 corners, then the mid-edge nodes of edges
  01, 12, 02, 03, 13, 23, `TET10_EDGES`), isoparametric (mid-edge nodes may lie off the straight edge, on
  a curved wall): four cells per element at the 4-point Gauss rule (exact for quadratics; Zienkiewicz,
  Taylor, Zhu, *The Finite Element Method*, 7th ed., Table 6.4), N_a = L_a (2 L_a - 1) at the corners,
  4 L_i L_j at the mid-edge nodes, L the barycentric coordinates. Linear tetrahedra lock in bending and
  near incompressibility where a wall is one element thick; the quadratic ones do not (softfd_sim/README.md,
  "Mesh convergence").

Lumped masses: the linear element's mass in quarters; the quadratic element's by HRZ (Hinton, Rock,
Zienkiewicz 1976: the consistent mass matrix's diagonal scaled to the element's mass; its row sums give
the corners negative masses), 1/36 at each corner and 4/27 at each mid-edge node.
"""

from __future__ import annotations

import numpy as np

TET10_EDGES = np.array([(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)])    # node 4 + k: mid-edge of edge k
_GAUSS_A, _GAUSS_B = 0.5854101966249685, 0.1381966011250105                # (5 +- 3 sqrt 5) / 20
_GAUSS_POINTS = np.array([[_GAUSS_A, _GAUSS_B, _GAUSS_B, _GAUSS_B], [_GAUSS_B, _GAUSS_A, _GAUSS_B, _GAUSS_B],
                          [_GAUSS_B, _GAUSS_B, _GAUSS_A, _GAUSS_B], [_GAUSS_B, _GAUSS_B, _GAUSS_B, _GAUSS_A]])
_DL = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])   # dL_i / dxi
_HRZ = np.r_[np.full(4, 1 / 36), np.full(6, 4 / 27)]


def integration_cells(rest: np.ndarray, tets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The cells of a mesh of linear (E, 4) or quadratic (E, 10) tetrahedra at rest positions (N, 3), m.

    Returns (cells (D, k) node indices, grads (D, k, 3) 1/m, weights (D,) m^3, owner (D,) element index),
    D = E (linear) or 4 E (quadratic: rows g E .. (g + 1) E - 1 are the elements at Gauss point g).
    ValueError if an element is inverted or degenerate at any of its points.
    """
    rest, tets = np.asarray(rest, float), np.asarray(tets, np.int64)
    if tets.ndim != 2 or tets.shape[1] not in (4, 10):
        raise ValueError(f'tets must be (E, 4) linear or (E, 10) quadratic tetrahedra, got shape {tets.shape}')
    if tets.shape[1] == 4:
        shape_gradients, rule = [_DL], [1.0]                     # dN_a/dxi of the linear element: constant
    else:
        shape_gradients = [np.concatenate([(4 * L[:, None] - 1) * _DL,
                                           4 * (L[TET10_EDGES[:, 1], None] * _DL[TET10_EDGES[:, 0]]
                                                + L[TET10_EDGES[:, 0], None] * _DL[TET10_EDGES[:, 1]])])
                           for L in _GAUSS_POINTS]
        rule = [0.25] * 4
    grads, weights = [], []
    x = rest[tets]                                               # (E, k, 3)
    for dN, w in zip(shape_gradients, rule):
        J = np.einsum('eai,aj->eij', x, dN)                      # dX/dxi at the point
        det = np.linalg.det(J)
        if np.any(det <= 0):
            raise ValueError(f'{np.sum(det <= 0)} inverted or degenerate elements in the rest mesh')
        grads.append(np.einsum('aj,eji->eai', dN, np.linalg.inv(J)))
        weights.append(w * det / 6.0)
    n = len(tets)
    return (np.tile(tets, (len(rule), 1)), np.ascontiguousarray(np.concatenate(grads)), np.concatenate(weights),
            np.tile(np.arange(n), len(rule)))


def element_volumes(rest: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """(E,) rest volumes of linear or quadratic (curved) tetrahedra, m^3."""
    _, _, weights, owner = integration_cells(rest, tets)
    return np.bincount(owner, weights, minlength=len(tets))


def lumped_masses(rest: np.ndarray, tets: np.ndarray, density) -> np.ndarray:
    """(N,) lumped nodal masses, kg, of linear or quadratic tetrahedra of density (E,) or scalar, kg/m^3."""
    tets = np.asarray(tets, np.int64)
    mass = np.broadcast_to(np.asarray(density, float), (len(tets),)) * element_volumes(rest, tets)
    share = np.full(4, 0.25) if tets.shape[1] == 4 else _HRZ
    return np.bincount(tets.ravel(), (mass[:, None] * share).ravel(), minlength=len(rest))
