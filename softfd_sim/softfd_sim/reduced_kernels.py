"""Compiled loops of the hyper-reduced trunk (`softfd_sim.reduced_trunk`): its sampled internal force and
energy, their clamped tangent, the chambers' modal volumes, and one backward Euler step in the reduced
coordinates, all in r-vectors, r x r matrices and the sampled cells and ring springs, never the mesh.

Why compiled: a reduced step has r = 30 unknowns and ~150 sampled cells; in numpy its cost was a few
hundred small array operations, each dominated by its call overhead (4 ms a step, about half of it in the
reduced force and tangent over the 136 cells). Here the products with q are matrix products (BLAS, through
numba's np.dot), the stresses one loop over the cells (`softfd_sim.materials.stress`), the tangent one loop
whose cell blocks are quadratic forms over the r modes at once (`softfd_sim.materials.tangent_form`) and one
matrix product, the springs one loop (`softfd_sim.rings`' law, written again here compiled), and the step's
Newton iterations (`newton_step`) run without returning to Python; between two tangents each step's secant
updates the tangent (`secant_update`, BFGS).

Arrays (C sampled cells, S sampled springs, r modes), stacked so that the products with q are matrix
products: ``cells`` = (F_ref (9 C,) the cells' F(x_ref) row-major, B (9 C, r) = dF/dq, BwT (r, 9 C) =
(w B)^T with w_c = xi_c w_c, weight (C,), params (C, N_PARAMS), fibre (C, 3), quats (C, 4) the cells'
polar rotations, warm-started, R (C, 3, 3) scratch, J (C,) det F_c of the last evaluation); ``rings`` =
(edge_ref (3 S,), E (3 S, r) = d(x_j - x_i)/dq, E^T (r, 3 S), stiffness (S,) zeta_e k_e, rest_length (S,));
``volumes`` = (c0 (n_c,), a1 (n_c, r), Q2 (n_c, r, r), G3 (n_c, r, r^2)) of `reduced_trunk.ModalVolumes`.
"""

from __future__ import annotations

import numba
import numpy as np

from softfd_sim.materials import COROTATIONAL, N_STATE, response, stress, tangent_form
from softfd_sim.polar import extract_rotation

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _cell_gradient(F_all, c, F):
    for i in range(3):
        for j in range(3):
            F[i, j] = F_all[9 * c + 3 * i + j]


@_jit
def sampled_forces(q, cells, rings, f):
    """The reduced internal force f (r,), N, at q (r,): -sum_c w_c B_c^T vec P_c - sum_e E_e^T t_e (cells and
    ring springs, module docstring). Returns the elastic energy, J; each cell's det F into ``cells``' J."""
    F_ref, B, BwT, weight, params, fibre, quats, R, J = cells
    edge_ref, E, ET, stiffness, rest = rings
    F_all = F_ref + np.dot(B, q)                                # (9 C,): every cell's F
    P_all = np.empty_like(F_all)
    F, P, S, A, fa = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
    energy = 0.0
    for c in range(params.shape[0]):
        _cell_gradient(F_all, c, F)
        J[c] = (F[0, 0] * (F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]) - F[0, 1] * (F[1, 0] * F[2, 2] - F[1, 2] * F[2, 0])
                + F[0, 2] * (F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]))
        if int(params[c, 0]) == COROTATIONAL:
            extract_rotation(F, quats[c], R[c], A, 30, 1e-13)
        energy += weight[c] * stress(params[c], F, R[c], fibre[c], P, S, fa)
        for i in range(3):
            for j in range(3):
                P_all[9 * c + 3 * i + j] = P[i, j]
    f[:] = -np.dot(BwT, P_all)
    if rest.shape[0]:
        edge = edge_ref + np.dot(E, q)                          # (3 S,): every spring's x_j - x_i
        tension = np.zeros_like(edge)
        for s in range(rest.shape[0]):
            e0, e1, e2 = edge[3 * s], edge[3 * s + 1], edge[3 * s + 2]
            length = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            stretch = length - rest[s]
            if stretch > 0.0:                                   # taut; slack springs carry nothing
                energy += 0.5 * stiffness[s] * stretch * stretch
                t = stiffness[s] * stretch / length             # k (l - L) d = t (x_j - x_i)
                tension[3 * s], tension[3 * s + 1], tension[3 * s + 2] = t * e0, t * e1, t * e2
        f -= np.dot(ET, tension)
    return energy


@_jit
def sampled_tangent(q, cells, rings, state, K):
    """The clamped reduced tangent K (r, r), N/m, at q: sum_c w_c B_c^T T_c B_c (T_c = dP/dF of
    `softfd_sim.materials.response`, its negative eigenvalues clamped) plus the taut springs' blocks
    (`softfd_sim.rings`). ``state`` (C, N_STATE): the cells' tangent states, warm-started and updated."""
    F_ref, B, BwT, weight, params, fibre, quats, R, J = cells
    edge_ref, E, ET, stiffness, rest = rings
    r = q.shape[0]
    n_cells = params.shape[0]
    F_all = F_ref + np.dot(B, q)
    F, P, A, Q, H, Bs = (np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),
                         np.empty((3, 3)), np.empty((3, 3)))
    D, dP, T, Tc = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((9, 9))
    w, psi, pairs = np.empty(3), np.empty(3), np.empty((3, 2))
    Y, HY = np.empty((9 * n_cells, r)), np.empty((9 * n_cells, r))     # each cell's form (`tangent_form`)
    for c in range(n_cells):
        _cell_gradient(F_all, c, F)
        extract_rotation(F, quats[c], R[c], A, 30, 1e-13)
        response(params[c], F, R[c], fibre[c], P, state[c], True, w, Q, H, Bs, pairs, psi)
        rows = slice(9 * c, 9 * c + 9)
        tangent_form(state[c], fibre[c], B[rows], Y[rows], HY[rows], D, dP, T, Tc)
        for i in range(9 * c, 9 * c + 9):
            for k in range(r):
                Y[i, k] *= weight[c]
    K[:] = np.dot(Y.T, HY)
    n_springs = rest.shape[0]
    if n_springs:
        edge = edge_ref + np.dot(E, q)
        KE = np.zeros((3 * n_springs, r))                       # K_e E_e, stacked (slack springs: 0)
        Ke = np.empty((3, 3))
        for s in range(n_springs):
            e = edge[3 * s:3 * s + 3]
            length = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            if length <= rest[s]:
                continue
            ratio = 1.0 - rest[s] / length                     # k [(L/l) d d^T + (1 - L/l) I]
            for i in range(3):
                for j in range(3):
                    Ke[i, j] = stiffness[s] * (1.0 - ratio) * e[i] * e[j] / (length * length)
                Ke[i, i] += stiffness[s] * ratio
            for i in range(3):
                for j in range(3):
                    for k in range(r):
                        KE[3 * s + i, k] += Ke[i, j] * E[3 * s + j, k]
        K += np.dot(ET, KE)
    for k in range(r):                                          # symmetric to round-off
        for m in range(k + 1, r):
            s_ = 0.5 * (K[k, m] + K[m, k])
            K[k, m] = s_
            K[m, k] = s_


@_jit
def modal_volumes(q, volumes, V, g):
    """The chambers' volumes V (n_c,), m^3, and gradients g (n_c, r) at q (r,), into V and g
    (`reduced_trunk.ModalVolumes`)."""
    c0, a1, Q2, G3 = volumes
    r = q.shape[0]
    qq = np.empty(r * r)
    for k in range(r):
        for m in range(r):
            qq[k * r + m] = q[k] * q[m]
    for i in range(c0.shape[0]):
        g2 = np.dot(Q2[i], q)
        g3 = np.dot(G3[i], qq)
        g[i] = a1[i] + g2 + g3
        V[i] = c0[i] + np.dot(a1[i] + 0.5 * g2 + g3 / 3.0, q)


@_jit
def _spd_solve(A, b):
    """x with A x = b for a symmetric positive definite A (r, r): Cholesky on a copy (4 us at r = 30 on this
    project's machine, np.linalg.solve 10.5 us in the same run); np.linalg.solve where a pivot is not
    positive."""
    r = b.shape[0]
    L = A.copy()
    for j in range(r):
        d = L[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return np.linalg.solve(A, b)
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, r):
            s = L[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    x = b.copy()
    for i in range(r):                                          # L y = b
        s = x[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(r - 1, -1, -1):                              # L^T x = y
        s = x[i]
        for k in range(i + 1, r):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@_jit
def newton_step(q0, w0, f0, e0, h, alpha, beta, K_t, K_s, fe, g, volume, mRT, p_atm, implicit_pressure,
                newton_tol, max_newton, cells, rings, w1, f1):
    """One backward Euler step in the reduced coordinates (`softfd_sim.reduced_trunk`'s equations): the
    velocity w1 (r,) at the step's end, from (q0, w0) and the force f0 and energy e0 there.

    h (s), alpha (1/s), beta (s): the step and the Rayleigh damping D = alpha I + beta K_t; K_t (r, r): the
    clamped tangent the damping and the Newton matrix use; K_s (r, r): the restraint; fe (r,): gravity and
    the restraint's force at q0; g (n_c, r): the chambers' volume gradients at q0, volume (n_c,) their
    volumes, mRT (n_c,) their air's m R T, J; implicit_pressure: the pressure at the step's end (False: at
    its start, explicit). newton_tol, max_newton: the stopping rule |res| <= newton_tol h (|f0| + |fe +
    g^T p0|). w1, f1: out, the velocity and the elastic force at q0 + h w1.

    The first iterate is the linearised step from w0 (as `softfd_sim.implicit_euler`'s); Newton iterations
    with a line search follow while the residual is above the rule. Returns (elastic energy at the end,
    Newton iterations after the linearised step, line-search halvings, |res| / scale).
    """
    r = q0.shape[0]
    n_c = volume.shape[0]
    p0 = mRT / volume - p_atm
    pressure0 = np.dot(g.T, p0)
    scale = h * (np.sqrt(np.sum(f0 ** 2)) + np.sqrt(np.sum((fe + pressure0) ** 2)))
    if scale == 0.0:
        scale = 1.0
    D = beta * K_t
    for k in range(r):
        D[k, k] += alpha

    def residual(w, f):
        if implicit_pressure:
            pf = np.dot(g.T, mRT / (volume + h * np.dot(g, w)) - p_atm)
        else:
            pf = pressure0
        return h * (f + fe + pf - h * np.dot(K_s, w)) - h * np.dot(D, w) - (w - w0)

    def potential(w, e):                                        # its gradient is -residual
        d = w - w0
        phi = (0.5 * np.dot(d, d) + 0.5 * h * np.dot(w, np.dot(D, w)) + e - h * np.dot(fe, w)
               + 0.5 * h * h * np.dot(w, np.dot(K_s, w)))
        if implicit_pressure:
            V1 = volume + h * np.dot(g, w)
            for i in range(n_c):
                phi += p_atm * V1[i] - mRT[i] * np.log(V1[i])
        else:
            phi -= h * np.dot(pressure0, w)
        return phi

    base = np.eye(r) + h * D + h * h * (K_t + K_s)

    def newton_matrix(w):                                       # + the air's stiffness sum_i k_i g_i g_i^T
        A = base.copy()
        if implicit_pressure:
            k_air = mRT / (volume + h * np.dot(g, w)) ** 2
            for i in range(n_c):
                A += (h * h * k_air[i]) * np.outer(g[i], g[i])
        return A

    # the linearised step from w0 (the elastic force f0 - h K_t w0 at q0 + h w0), then the residual there
    w1[:] = w0 + _spd_solve(newton_matrix(w0), residual(w0, f0 - h * np.dot(K_t, w0)))
    e1 = sampled_forces(q0 + h * w1, cells, rings, f1)
    res = residual(w1, f1)
    norm = np.sqrt(np.dot(res, res))
    wt, ft = np.empty(r), np.empty(r)
    iterations, halvings = 0, 0
    while norm > newton_tol * scale and iterations < max_newton:
        iterations += 1
        delta = _spd_solve(newton_matrix(w1), res)
        phi0, slope, step = potential(w1, e1), np.dot(res, delta), 1.0
        et = e1
        for _ in range(10):
            wt[:] = w1 + step * delta
            et = sampled_forces(q0 + h * wt, cells, rings, ft)
            if potential(wt, et) <= phi0 - 1e-4 * step * slope:
                break
            step *= 0.5
            halvings += 1
        w1[:] = wt
        f1[:] = ft
        e1 = et
        res = residual(w1, f1)
        norm = np.sqrt(np.dot(res, res))
    return e1, iterations, halvings, norm / scale


@_jit
def secant_update(K, s, y):
    """The BFGS update of the tangent K (r, r), N/m, in place, from a step s = q1 - q0 (r,) and the force's
    change y = -(f_r(q1) - f_r(q0)) (r,): K s = y afterwards, K symmetric, positive definite kept. Skipped
    (False returned) where the step shows no positive curvature, y.s <= 1e-8 |y| |s|, or is too short to
    measure it (|s| = 0)."""
    ys = np.dot(y, s)
    if not ys > 1e-8 * np.sqrt(np.dot(y, y) * np.dot(s, s)):
        return False
    Ks = np.dot(K, s)
    sKs = np.dot(s, Ks)
    if not sKs > 0.0:
        return False
    r = s.shape[0]
    for k in range(r):
        for m in range(r):
            K[k, m] += y[k] * y[m] / ys - Ks[k] * Ks[m] / sKs
    return True


def new_tangent_state(n_cells: int) -> np.ndarray:
    """A fresh (C, N_STATE) tangent state for `sampled_tangent` (identity eigenvectors)."""
    state = np.zeros((n_cells, N_STATE))
    state[:, 9:18] = np.eye(3).reshape(-1)
    return state
