"""Compiled per-element kernels of the corotational FEM (numba).

Why compiled: each time step evaluates, for every tetrahedron, a 3x3
deformation gradient, its rotation, a stress and four nodal forces, and the
implicit solve needs several stiffness products. With numpy these are a
dozen batched (E, 3, 3) operations, each dominated by per-call overhead on
3x3 blocks: profiled at 20 ms per force evaluation on the 1k-node mesh
(BENCHMARKS.md), ten times the whole real-time step budget. One fused loop
per element does the same arithmetic in well under a millisecond.

The formulas are those of `softfd_sim.elasticity` (its docstring; its numpy
methods are the reference the tests compare these kernels with):

    F = D_s D_m^-1,  F = R S (polar),  eps = sym(R^T F) - I,
    sigma = lambda tr(eps) I + 2 mu eps,  f_a = -V R sigma grad N_a.

The rotation is the polar rotation of F, found by a Newton iteration on
quaternions (`_extract_rotation`) warm-started from the previous step's
rotation; it converges in one or two iterations per step, and stays a proper
rotation (never a reflection) for an inverted element, with the robust
scalar step of Mueller et al., "A Robust Method to Extract the Rotational
Part of Deformations" (MIG 2016), as fallback.

The element loops run in parallel: each thread takes a contiguous block of
elements and scatters into its own node-force buffer; the buffers are summed
at the end (no locks, one parallel region per call).
"""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, nogil=True)
_parallel = numba.njit(cache=True, nogil=True, parallel=True)


@_jit
def _quat_to_mat(q, R):
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@_jit
def _extract_rotation(F, q, R, A, max_iter, tol):
    """Polar rotation of F (3x3) into R, by Newton iteration from quaternion q (updated in place).

    A is 3x3 scratch.

    With A = R^T F and S = sym(A), the step R <- R exp([w]x) that makes A
    symmetric to first order solves (tr(S) I - S) w = (A32 - A23, A13 - A31, A21 - A12):
    quadratic convergence, a couple of iterations from the previous step's rotation.
    Where tr(S) I - S is near singular (an element turned inside out) the step falls
    back to w = axial / tr(S) (the scalar step of Mueller et al. 2016), which stays defined.
    """
    for _ in range(max_iter):
        _quat_to_mat(q, R)
        for r in range(3):
            for c in range(3):
                A[r, c] = R[0, r] * F[0, c] + R[1, r] * F[1, c] + R[2, r] * F[2, c]
        g0 = A[2, 1] - A[1, 2]
        g1 = A[0, 2] - A[2, 0]
        g2 = A[1, 0] - A[0, 1]
        tr = A[0, 0] + A[1, 1] + A[2, 2]
        # M = tr(S) I - S, S = sym(A)
        m00, m11, m22 = tr - A[0, 0], tr - A[1, 1], tr - A[2, 2]
        m01 = -0.5 * (A[0, 1] + A[1, 0])
        m02 = -0.5 * (A[0, 2] + A[2, 0])
        m12 = -0.5 * (A[1, 2] + A[2, 1])
        c00 = m11 * m22 - m12 * m12
        c01 = m02 * m12 - m01 * m22
        c02 = m01 * m12 - m02 * m11
        det = m00 * c00 + m01 * c01 + m02 * c02
        if tr > 0.0 and det > 1e-6 * tr * tr * tr:
            c11 = m00 * m22 - m02 * m02
            c12 = m01 * m02 - m00 * m12
            c22 = m00 * m11 - m01 * m01
            wx = (c00 * g0 + c01 * g1 + c02 * g2) / det
            wy = (c01 * g0 + c11 * g1 + c12 * g2) / det
            wz = (c02 * g0 + c12 * g1 + c22 * g2) / det
        else:
            scale = 1.0 / (abs(tr) + 1e-300)
            wx, wy, wz = g0 * scale, g1 * scale, g2 * scale
        angle = np.sqrt(wx * wx + wy * wy + wz * wz)
        if angle < tol:
            break
        if angle > 1.0:                      # damp far-from-converged steps
            wx, wy, wz, angle = wx / angle, wy / angle, wz / angle, 1.0
        s = np.sin(0.5 * angle) / angle
        dw, dx, dy, dz = np.cos(0.5 * angle), wx * s, wy * s, wz * s
        w, x, y, z = q[0], q[1], q[2], q[3]
        q[0] = w * dw - x * dx - y * dy - z * dz      # q <- q (x) dq (rotation in the local frame)
        q[1] = w * dx + x * dw + y * dz - z * dy
        q[2] = w * dy - x * dz + y * dw + z * dx
        q[3] = w * dz + x * dy - y * dx + z * dw
        norm = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
        for k in range(4):
            q[k] /= norm
    _quat_to_mat(q, R)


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
def _scatter_stress(R, G, offset, lam, mu, vol, grad_N, tets, e, out, sign, A, S, P):
    """out[node_a] += sign * (-V R sigma(sym(R^T G) - offset I) grad N_a); A, S, P: 3x3 scratch."""
    for r in range(3):
        for c in range(3):
            A[r, c] = R[0, r] * G[0, c] + R[1, r] * G[1, c] + R[2, r] * G[2, c]
    tr = A[0, 0] + A[1, 1] + A[2, 2] - 3.0 * offset
    for r in range(3):
        for c in range(3):
            S[r, c] = mu * (A[r, c] + A[c, r])
        S[r, r] += lam * tr - 2.0 * mu * offset
    for r in range(3):
        for c in range(3):
            P[r, c] = R[r, 0] * S[0, c] + R[r, 1] * S[1, c] + R[r, 2] * S[2, c]
    for a in range(4):
        node = tets[e, a]
        for r in range(3):
            out[node, r] -= sign * vol * (P[r, 0] * grad_N[e, a, 0] + P[r, 1] * grad_N[e, a, 1]
                                          + P[r, 2] * grad_N[e, a, 2])


@_parallel
def corotational_forces(x, tets, Dm_inv, grad_N, vol, lam, mu, quats, R_out, f_out, n_chunks):
    """Element rotations (into R_out, warm-starting quats) and internal forces f_out (N, 3), N.

    n_chunks: element blocks run in parallel (the number of threads).
    Returns the number of inverted elements (det F <= 0).
    """
    bounds = np.linspace(0, tets.shape[0], n_chunks + 1).astype(np.int64)
    partial = np.zeros((n_chunks, f_out.shape[0], 3))
    inverted = 0
    for t in numba.prange(n_chunks):
        F, A, S, P = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        out = partial[t]
        for e in range(bounds[t], bounds[t + 1]):
            _element_gradient(x, tets, Dm_inv, e, F)
            det = (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1])
                   - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
                   + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))
            if det <= 0.0:
                inverted += 1
            _extract_rotation(F, quats[e], R_out[e], A, 30, 1e-13)
            _scatter_stress(R_out[e], F, 1.0, lam[e], mu[e], vol[e], grad_N, tets, e, out, 1.0, A, S, P)
    f_out[:] = partial.sum(axis=0)
    return inverted


@_parallel
def corotational_product(dx, tets, Dm_inv, grad_N, vol, lam, mu, R, out, n_chunks):
    """out = K_R dx (N, 3), N, for node displacements dx (N, 3), rotations R (E, 3, 3) fixed."""
    bounds = np.linspace(0, tets.shape[0], n_chunks + 1).astype(np.int64)
    partial = np.zeros((n_chunks, out.shape[0], 3))
    for t in numba.prange(n_chunks):
        G, A, S, P = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        acc = partial[t]
        for e in range(bounds[t], bounds[t + 1]):
            _element_gradient(dx, tets, Dm_inv, e, G)
            _scatter_stress(R[e], G, 0.0, lam[e], mu[e], vol[e], grad_N, tets, e, acc, -1.0, A, S, P)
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
            _extract_rotation(total[i], quats[i], out[i], A, 30, 1e-13)
