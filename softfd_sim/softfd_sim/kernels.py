"""Compiled loops of the FEM over its integration cells (numba): internal forces, tangent products, node
rotations. A cell (`softfd_sim.elements`) is one integration point of an element: its k nodes (4 for a
linear tetrahedron, 10 for a quadratic one), their shape-function gradients there and a weight.

Why compiled: each time step evaluates, for every tetrahedron, a 3x3 deformation gradient, its rotation
and singular values, a stress and four nodal forces, and the implicit solve needs several stiffness
products. With numpy these are a dozen batched (E, 3, 3) operations, each dominated by per-call overhead
on 3x3 blocks: profiled at 20 ms per force evaluation on the 1k-node mesh (BENCHMARKS.md), ten times the
whole real-time step budget. One fused loop per element does the same arithmetic in well under a
millisecond.

The loops only gather, call the material and scatter: F = sum_a x_a grad N_a^T (as differences to the
cell's first node: the gradients sum to zero), R = the polar rotation of F (`softfd_sim.polar`,
warm-started), P and the tangent state from `softfd_sim.materials.response`, f_a = -w P grad N_a; a
stiffness product applies `materials.tangent_product` to dF = sum_a dx_a grad N_a^T. The constitutive law
is written there, once.

The loops run in parallel: each thread takes a contiguous block of cells and scatters into
its own node-force buffer; the buffers are summed at the end (no locks, one parallel region per call).
"""

from __future__ import annotations

import numba
import numpy as np

from softfd_sim.materials import response, tangent_product
from softfd_sim.polar import extract_rotation

_jit = numba.njit(cache=True, nogil=True)
_parallel = numba.njit(cache=True, nogil=True, parallel=True)


@_jit
def _cell_gradient(x, cells, grads, e, G):
    """G = sum_a (x_a - x_0) grad N_a^T over cell e's nodes (x may be positions or displacements)."""
    i0 = cells[e, 0]
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for a in range(1, cells.shape[1]):
                acc += (x[cells[e, a], r] - x[i0, r]) * grads[e, a, c]
            G[r, c] = acc


@_jit
def _scatter(P, weight, grads, cells, e, out, sign):
    """out[node_a] += sign w P grad N_a for the nodes of cell e."""
    for a in range(cells.shape[1]):
        node = cells[e, a]
        for r in range(3):
            out[node, r] += sign * weight * (P[r, 0] * grads[e, a, 0] + P[r, 1] * grads[e, a, 1]
                                             + P[r, 2] * grads[e, a, 2])


@_parallel
def element_forces(x, cells, grads, weights, params, fibre, quats, R_out, state, warm, J_out, f_out, n_chunks):
    """Internal forces f_out (N, 3), N, at positions x (N, 3); each cell's rotation into R_out (warm-starting
    quats), its tangent state (`materials.response`) into state (D, N_STATE), warm-started from the state
    there when ``warm``, and J = det F into J_out (D,).

    cells (D, k), grads (D, k, 3), weights (D,): the integration cells (`softfd_sim.elements`);
    params (D, N_PARAMS): each cell's material row; fibre (D, 3): fibre directions (zeros: none).
    n_chunks: cell blocks run in parallel (the number of threads).
    Returns the elastic energy, in joules. (Per-chunk sums and a J array rather than scalar reductions across the
    parallel loop: with those this loop ran 1.5-2x slower, BENCHMARKS.md.)
    """
    bounds = np.linspace(0, cells.shape[0], n_chunks + 1).astype(np.int64)
    partial = np.zeros((n_chunks, f_out.shape[0], 3))
    energies = np.zeros(n_chunks)
    for t in numba.prange(n_chunks):
        F, A, P, Q = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        H, B = np.empty((3, 3)), np.empty((3, 3))
        w, psi, pairs = np.empty(3), np.empty(3), np.empty((3, 2))
        out = partial[t]
        energy = 0.0
        for e in range(bounds[t], bounds[t + 1]):
            _cell_gradient(x, cells, grads, e, F)
            J_out[e] = (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
                        - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
                        + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))
            extract_rotation(F, quats[e], R_out[e], A, 30, 1e-13)
            energy += weights[e] * response(params[e], F, R_out[e], fibre[e], P, state[e], warm, w, Q, H, B, pairs,
                                            psi)
            _scatter(P, weights[e], grads, cells, e, out, -1.0)
        energies[t] = energy
    f_out[:] = partial.sum(axis=0)
    return energies.sum()


@_parallel
def element_product(dx, cells, grads, weights, fibre, state, out, n_chunks):
    """out = K dx (N, 3), N, for node displacements dx (N, 3): the clamped tangent of the last
    `element_forces` (its state), assembled over the cells."""
    bounds = np.linspace(0, cells.shape[0], n_chunks + 1).astype(np.int64)
    partial = np.zeros((n_chunks, out.shape[0], 3))
    for t in numba.prange(n_chunks):
        G, dP, T = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        acc = partial[t]
        for e in range(bounds[t], bounds[t + 1]):
            _cell_gradient(dx, cells, grads, e, G)
            tangent_product(state[e], fibre[e], G, dP, T)
            _scatter(dP, weights[e], grads, cells, e, acc, 1.0)
    out[:] = partial.sum(axis=0)


@_parallel
def node_rotations(cells, weights, R, quats, out, n_chunks):
    """Per-node rotation (N, 3, 3): polar rotation of the weighted sum of the rotations of the cells at the node.

    quats (N, 4) warm-starts the extraction and is updated.
    """
    n = out.shape[0]
    bounds = np.linspace(0, cells.shape[0], n_chunks + 1).astype(np.int64)
    partial = np.zeros((n_chunks, n, 3, 3))
    for t in numba.prange(n_chunks):
        acc = partial[t]
        for e in range(bounds[t], bounds[t + 1]):
            for a in range(cells.shape[1]):
                node = cells[e, a]
                for r in range(3):
                    for c in range(3):
                        acc[node, r, c] += weights[e] * R[e, r, c]
    total = partial.sum(axis=0)
    node_bounds = np.linspace(0, n, n_chunks + 1).astype(np.int64)
    for t in numba.prange(n_chunks):
        A = np.empty((3, 3))
        for i in range(node_bounds[t], node_bounds[t + 1]):
            extract_rotation(total[i], quats[i], out[i], A, 30, 1e-13)
