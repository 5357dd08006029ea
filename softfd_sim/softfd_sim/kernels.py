"""Compiled per-element loops of the FEM (numba): internal forces, tangent products, node rotations.

Why compiled: each time step evaluates, for every tetrahedron, a 3x3 deformation gradient, its rotation
and singular values, a stress and four nodal forces, and the implicit solve needs several stiffness
products. With numpy these are a dozen batched (E, 3, 3) operations, each dominated by per-call overhead
on 3x3 blocks: profiled at 20 ms per force evaluation on the 1k-node mesh (BENCHMARKS.md), ten times the
whole real-time step budget. One fused loop per element does the same arithmetic in well under a
millisecond.

The loops only gather, call the material and scatter: F = D_s D_m^-1, R = the polar rotation of F
(`softfd_sim.polar`, warm-started), P and the tangent state from `softfd_sim.materials.response`,
f_a = -V P grad N_a; a stiffness product applies `materials.tangent_product` to dF = dX D_m^-1. The
constitutive law is written there, once.

The element loops run in parallel: each thread takes a contiguous block of elements and scatters into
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
def _element_gradient(x, tets, Dm_inv, e, G):
    """G = D_s(x) D_m^-1 for element e (x may be positions or displacements)."""
    i0 = tets[e, 0]
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(3):
                acc += (x[tets[e, k + 1], r] - x[i0, r]) * Dm_inv[e, k, c]
            G[r, c] = acc


@_jit
def _scatter(P, vol, grad_N, tets, e, out, sign):
    """out[node_a] += sign V P grad N_a for the four nodes of element e."""
    for a in range(4):
        node = tets[e, a]
        for r in range(3):
            out[node, r] += sign * vol * (P[r, 0] * grad_N[e, a, 0] + P[r, 1] * grad_N[e, a, 1]
                                          + P[r, 2] * grad_N[e, a, 2])


@_parallel
def element_forces(x, tets, Dm_inv, grad_N, vol, params, fibre, quats, R_out, state, warm, J_out, f_out, n_chunks):
    """Internal forces f_out (N, 3), N, at positions x (N, 3); element rotations into R_out (warm-starting
    quats), each element's tangent state (`materials.response`) into state (E, N_STATE), warm-started
    from the state there when ``warm``, and J = det F into J_out (E,).

    params (E, N_PARAMS): each element's material row; fibre (E, 3): fibre directions (zeros: none).
    n_chunks: element blocks run in parallel (the number of threads).
    Returns the elastic energy, in joules. (Per-chunk sums and a J array rather than scalar reductions across the
    parallel loop: with those this loop ran 1.5-2x slower, BENCHMARKS.md.)
    """
    bounds = np.linspace(0, tets.shape[0], n_chunks + 1).astype(np.int64)
    partial = np.zeros((n_chunks, f_out.shape[0], 3))
    energies = np.zeros(n_chunks)
    for t in numba.prange(n_chunks):
        F, A, P, Q = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        H, B = np.empty((3, 3)), np.empty((3, 3))
        w, psi, pairs = np.empty(3), np.empty(3), np.empty((3, 2))
        out = partial[t]
        energy = 0.0
        for e in range(bounds[t], bounds[t + 1]):
            _element_gradient(x, tets, Dm_inv, e, F)
            J_out[e] = (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
                        - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
                        + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))
            extract_rotation(F, quats[e], R_out[e], A, 30, 1e-13)
            energy += vol[e] * response(params[e], F, R_out[e], fibre[e], P, state[e], warm, w, Q, H, B, pairs, psi)
            _scatter(P, vol[e], grad_N, tets, e, out, -1.0)
        energies[t] = energy
    f_out[:] = partial.sum(axis=0)
    return energies.sum()


@_parallel
def element_product(dx, tets, Dm_inv, grad_N, vol, fibre, state, out, n_chunks):
    """out = K dx (N, 3), N, for node displacements dx (N, 3): the clamped tangent of the last
    `element_forces` (its state), assembled over the elements."""
    bounds = np.linspace(0, tets.shape[0], n_chunks + 1).astype(np.int64)
    partial = np.zeros((n_chunks, out.shape[0], 3))
    for t in numba.prange(n_chunks):
        G, dP, T = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        acc = partial[t]
        for e in range(bounds[t], bounds[t + 1]):
            _element_gradient(dx, tets, Dm_inv, e, G)
            tangent_product(state[e], fibre[e], G, dP, T)
            _scatter(dP, vol[e], grad_N, tets, e, acc, 1.0)
    out[:] = partial.sum(axis=0)


@_parallel
def node_rotations(tets, vol, R, quats, out, n_chunks):
    """Per-node rotation (N, 3, 3): polar rotation of the volume-weighted sum of element rotations.

    quats (N, 4) warm-starts the extraction and is updated.
    """
    n = out.shape[0]
    bounds = np.linspace(0, tets.shape[0], n_chunks + 1).astype(np.int64)
    partial = np.zeros((n_chunks, n, 3, 3))
    for t in numba.prange(n_chunks):
        acc = partial[t]
        for e in range(bounds[t], bounds[t + 1]):
            for a in range(4):
                node = tets[e, a]
                for r in range(3):
                    for c in range(3):
                        acc[node, r, c] += vol[e] * R[e, r, c]
    total = partial.sum(axis=0)
    node_bounds = np.linspace(0, n, n_chunks + 1).astype(np.int64)
    for t in numba.prange(n_chunks):
        A = np.empty((3, 3))
        for i in range(node_bounds[t], node_bounds[t + 1]):
            extract_rotation(total[i], quats[i], out[i], A, 30, 1e-13)
