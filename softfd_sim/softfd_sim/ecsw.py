"""Energy-conserving sampling and weighting (ECSW): a few integration cells, with positive weights, that
reproduce a reduced model's internal force over training snapshots (the hyper-reduction of
`softfd_sim.reduced_model`).

Farhat, Avery, Chapman, Cortial, "Dimensional reduction of nonlinear finite element dynamic models with
finite rotations and energy-based mesh sampling and weighting for computational efficiency", Int. J.
Numer. Meth. Eng. 98 (2014) 625-662; Farhat, Chapman, Avery, "Structure-preserving, stability, and
accuracy properties of the energy-conserving sampling and weighting method for the hyper reduction of
nonlinear finite element dynamic models", IJNME 102 (2015) 1077-1110. SOFA's ModelOrderReduction plugin
reduces soft robots this way (Goury and Duriez, "Fast, generic, and reliable control and simulation of
soft robots using model order reduction", IEEE Trans. Robotics 34 (2018) 1565-1576).

With V the reduced basis (n, r) and g_c(x) = V^T f_c(x) the reduced internal force of cell c (f_c its
contribution to the FEM's internal force, eq. 9), the reduced force is sum_c g_c(x). ECSW looks for
weights xi >= 0, most of them zero, such that over the training snapshots x_s

    | sum_c xi_c g_c(x_s) - sum_c g_c(x_s) |  <=  tau | sum_c g_c(x_s) |      (stacked over s),

a non-negative least-squares problem G xi ~ b with G (S r, D) and b = G 1. `sparse_nnls` solves it by
Lawson and Hanson's active-set algorithm (Solving Least Squares Problems, 1974, ch. 23), stopped as soon
as the residual meets tau: each outer iteration adds one cell, so the solution has as few cells as the
tolerance allows (Chapman, Avery, Collins, Farhat, "Accelerated mesh sampling for the hyper reduction of
nonlinear computational models", IJNME 109 (2017), for this use). The weights are non-negative, so the
sampled force stays the gradient of an energy, sum_c xi_c w_c W(F_c): the reduced model keeps the full
one's energy structure, and with it its stability.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def sparse_nnls(G: np.ndarray, b: np.ndarray, tol: float, max_terms: int | None = None) -> np.ndarray:
    """Sparse x >= 0 with |G x - b| <= tol |b| (Lawson-Hanson active set, stopped at the tolerance).

    G : (m, n) columns (the cells' contributions), b : (m,) target, tol : relative residual in (0, 1).
    max_terms : at most this many non-zeros (default: n). Returns x (n,). RuntimeError if the tolerance is
    not met within ``max_terms`` non-zeros (the columns cannot reproduce b that closely).

    The iterations work on the normal equations of the active columns: G^T G's columns are computed once,
    as each column enters, so an iteration costs O(k n + k^3) for k active columns instead of a least-squares
    solve of O(m k^2) (m = snapshots x modes is the large dimension: fitting 400 cells of 3510 went from
    minutes to seconds). Their condition is that of the active columns squared, harmless at the tolerances
    ECSW asks (a residual of 1e-3 |b| is a 1e-6 |b|^2 difference).
    """
    G, b = np.asarray(G, float), np.asarray(b, float)
    if G.ndim != 2 or b.shape != (G.shape[0],) or not (np.all(np.isfinite(G)) and np.all(np.isfinite(b))):
        raise ValueError(f'need finite G (m, n) and b (m,), got shapes {G.shape} and {b.shape}')
    if not 0 < tol < 1:
        raise ValueError(f'tolerance must be in (0, 1), got {tol}')
    m, n = G.shape
    max_terms = n if max_terms is None else int(max_terms)
    scale = np.linalg.norm(G, axis=0)
    scale[scale == 0] = 1.0
    A = G / scale                                   # unit columns: the greedy choice compares directions
    Atb, bb = A.T @ b, float(b @ b)
    gram = {}                                       # column j of A^T A, for every column that was active
    x = np.zeros(n)
    active = np.zeros(n, bool)
    skip = np.zeros(n, bool)                        # columns the solve dropped as soon as they came in

    target = tol * np.sqrt(bb)
    norm = np.sqrt(bb)
    while norm > target:
        if active.sum() >= max_terms:
            raise RuntimeError(f'ECSW: residual {norm / np.sqrt(bb):.3g} of |b| with {max_terms} cells, above '
                               f'the tolerance {tol}')
        idx = np.flatnonzero(active)
        w = Atb - sum((x[j] * gram[j] for j in idx), np.zeros(n))     # A^T (b - A x)
        w[active | skip] = -np.inf
        j = int(np.argmax(w))
        if not w[j] > 0:
            raise RuntimeError(f'ECSW: no cell lowers the residual ({norm / np.sqrt(bb):.3g} of |b|), above '
                               f'the tolerance {tol}')
        if j not in gram:
            gram[j] = A.T @ A[:, j]
        active[j] = True
        while True:                                  # the unconstrained solve on the active set, stepped back
            idx = np.flatnonzero(active)             # until every active weight is positive
            Gaa = np.array([gram[k][idx] for k in idx])
            try:
                z = scipy.linalg.solve(Gaa, Atb[idx], assume_a='pos', check_finite=False)
            except (np.linalg.LinAlgError, ValueError):
                z = np.linalg.lstsq(Gaa, Atb[idx], rcond=None)[0]
            if np.all(z > 0):
                x[idx] = z
                break
            neg = z <= 0
            step = np.min(x[idx][neg] / (x[idx][neg] - z[neg]))
            x[idx] += step * (z - x[idx])
            active[idx[x[idx] <= 1e-12 * max(1.0, x[idx].max())]] = False
            x[~active] = 0.0
        skip[j] = not active[j]                      # numerically dependent on the active cells
        xa = x[idx]                                  # |b - A x| from the active block the solve used
        norm = np.sqrt(max(bb - 2 * xa @ Atb[idx] + xa @ Gaa @ xa, 0.0))
    return x / scale
