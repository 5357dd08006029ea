"""Constitutive laws of the trunk: strain energy W(F), first Piola stress P = dW/dF and a positive
semi-definite tangent dP/dF, per element, for the compiled element loops and for numpy callers.

The internal force F(q) of the paper's FEM model (eq. 9) is -sum_e V_e P(F_e) grad N_a; this module is
the one place where P and its tangent are written (`softfd_sim.kernels` runs the element loops and
calls `response` / `tangent_product` here; `Material` evaluates the same compiled code on arrays).

Isotropic part, in the principal stretches s = (s_0, s_1, s_2) of F = U diag(s) V^T (a rotation-variant
SVD: U and V proper rotations, so an inverted element has one negative s_i; obtained from the polar
decomposition F = R S that the kernels keep warm, and the eigen-decomposition S = V diag(s) V^T):

- ``YEOH`` (Neo-Hookean is Yeoh with C_2 = C_3 = 0), in the stable form of Smith, de Goes and Kim,
  "Stable Neo-Hookean Flesh Simulation", ACM TOG 37(2), 2018, extended to Yeoh's polynomial:

      W = sum_k C_k (I_C - 3)^k - 2 C_1 (J - 1) + lam/2 (J - 1)^2,   I_C = |F|^2,  J = det F.

  It has no log J and no J^(-2/3): it is defined, smooth and restoring for every F, inverted ones too,
  and stays stable as lam grows (near incompressibility). It is stress-free at F = I; at small strain it
  is linear elasticity with shear modulus mu = 2 C_1 and Lame lambda = lam - mu + 8 C_2, so ``lam`` is
  set from the small-strain bulk modulus kappa: lam = kappa + mu/3 - 8 C_2. Where J = 1 it is the
  incompressible Yeoh law W = sum_k C_k (I_1 - 3)^k of the published fits.
- ``COROTATIONAL`` linear: W = mu |S - I|^2 + lambda/2 tr(S - I)^2 (SOFA's TetrahedronFEMForceField,
  "polar"): linear material on the rotated small strain, kept for comparison. Its tangent is SOFA's,
  dP = R C(sym(R^T dF)) with the rotation held fixed (the twist modes below get no stiffness), not the
  exact Hessian: positive semi-definite without clamping, and the plant of the earlier sessions.

Fibres (tension only), for the hoop-reinforced chamber walls: with a the unit fibre direction in the
rest shape and I_4 = |F a|^2,

      W_f = E_f / 8 (I_4 - 1)^2  for I_4 > 1, else 0,

so that at small strain the fibres add Young's modulus E_f along a and nothing under compression.

Tangent: the Hessian of the isotropic part in the frame of the SVD (Teran, Sifakis, Irving, Fedkiw,
"Robust Quasistatic Finite Elements and Flesh Simulation", SCA 2005; Smith, de Goes, Kim, "Analytic
Eigensystems for Isotropic Distortion Energies", ACM TOG 38(1), 2019) is block diagonal: the 3x3 block
d2W/ds_i ds_j on the stretches, and for each pair (i, j) two eigenvalues, (psi_i - psi_j)/(s_i - s_j)
for the symmetric (shear) mode and (psi_i + psi_j)/(s_i + s_j) for the antisymmetric (twist) mode,
psi_i = dW/ds_i. Every negative eigenvalue is clamped to 0, so the assembled stiffness is positive
semi-definite and CG applies (Teran et al.'s projection); where no eigenvalue is negative this is the
exact Hessian. The fibre Hessian is positive semi-definite wherever the fibre is taut.

Units: stresses and moduli Pa, energy density J/m^3. Arrays: F (..., 3, 3), fibre directions (..., 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from softfd_sim.polar import extract_rotation

COROTATIONAL = 0
YEOH = 1
# parameter vector of one element (the kernels' per-element row): law, a_1, a_2, a_3, lam, E_f
#   COROTATIONAL: a_1 = mu, lam = Lame lambda;  YEOH: a_1..a_3 = C_1..C_3, lam as in the docstring
N_PARAMS = 6
# per-element state a force pass leaves for the tangent products (`tangent_product`):
#   U (9), V (9), the clamped 3x3 stretch block (9), shear and twist eigenvalues of pairs 12, 02, 01 (6),
#   the fibre coefficients c_1 = E_f/2 (I_4 - 1), c_2 = E_f (2) and F a (3), and the law (1).
#   COROTATIONAL keeps only R (in U's place), mu and lambda (in the stretch block's first two slots):
#   its tangent needs no SVD frame.
N_STATE = 39
_LAW = 38

_jit = numba.njit(cache=True, nogil=True)
_inline = numba.njit(cache=True, nogil=True, inline='always')   # small laws inside the cell loops


@_jit
def _sym_eig3(A, w, Q, B):
    """Eigen-decomposition of a symmetric 3x3 A = Q diag(w) Q^T by cyclic Jacobi rotations, starting from
    the rotation Q given (a previous step's eigenvectors: then B = Q^T A Q is nearly diagonal and one
    sweep or two suffice; the identity from scratch). Q stays a proper rotation. B: 3x3 scratch."""
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                for m in range(3):
                    acc += Q[k, i] * A[k, m] * Q[m, j]
            B[i, j] = acc
    for _ in range(12):
        off = B[0, 1] ** 2 + B[0, 2] ** 2 + B[1, 2] ** 2
        if off <= 1e-30 * (B[0, 0] ** 2 + B[1, 1] ** 2 + B[2, 2] ** 2) + 1e-300:
            break
        for pair in range(3):
            p = 0 if pair < 2 else 1
            q = 1 if pair == 0 else 2
            if B[p, q] == 0.0:
                continue
            theta = (B[q, q] - B[p, p]) / (2.0 * B[p, q])
            t = (1.0 if theta >= 0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
            c = 1.0 / np.sqrt(t * t + 1.0)
            s = t * c
            for k in range(3):                       # B <- J^T B J
                bkp, bkq = B[k, p], B[k, q]
                B[k, p], B[k, q] = c * bkp - s * bkq, s * bkp + c * bkq
            for k in range(3):
                bpk, bqk = B[p, k], B[q, k]
                B[p, k], B[q, k] = c * bpk - s * bqk, s * bpk + c * bqk
            for k in range(3):                       # Q <- Q J
                qkp, qkq = Q[k, p], Q[k, q]
                Q[k, p], Q[k, q] = c * qkp - s * qkq, s * qkp + c * qkq
    for i in range(3):
        w[i] = B[i, i]


@_jit
def _clamp_psd3(A, w, Q, B):
    """A (symmetric 3x3) replaced in place by its projection onto the PSD cone (negative eigenvalues -> 0).
    w, Q, B: scratch."""
    # Sylvester's criterion first: most elements' blocks are positive definite and need no eigen-solve
    m1 = A[0, 0]
    m2 = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    m3 = (A[0, 0] * (A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]) - A[0, 1] * (A[1, 0] * A[2, 2] - A[1, 2] * A[2, 0])
          + A[0, 2] * (A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]))
    if m1 > 0.0 and m2 > 0.0 and m3 > 0.0:
        return
    for i in range(3):
        for j in range(3):
            Q[i, j] = 1.0 if i == j else 0.0
    _sym_eig3(A, w, Q, B)
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                if w[k] > 0.0:
                    acc += Q[i, k] * w[k] * Q[j, k]
            A[i, j] = acc


@_inline
def _yeoh(p, I_C, J):
    """The YEOH law's energy density W(I_C, J) (J/m^3) and its derivatives (f1 = df/dI_C, f2 = d2f/dI_C2,
    g1 = dg/dJ), W = f(I_C) + g(J) (module docstring)."""
    c1, c2, c3, lam = p[1], p[2], p[3], p[4]
    d = I_C - 3.0
    f = d * (c1 + d * (c2 + d * c3))
    f1 = c1 + d * (2.0 * c2 + 3.0 * d * c3)
    f2 = 2.0 * c2 + 6.0 * d * c3
    g = (J - 1.0) * (-2.0 * c1 + 0.5 * lam * (J - 1.0))
    g1 = -2.0 * c1 + lam * (J - 1.0)
    return f + g, f1, f2, g1


@_jit
def _isotropic(p, s, psi, H, pairs):
    """Energy density of the YEOH law at stretches s (3,); fills psi = dW/ds (3,), the stretch block
    H = d2W/ds2 (3, 3) and pairs (3, 2): (shear, twist) eigenvalues of the pair without index k in row k."""
    lam = p[4]
    W, f1, f2, g1 = _yeoh(p, s[0] * s[0] + s[1] * s[1] + s[2] * s[2], s[0] * s[1] * s[2])
    for i in range(3):
        Ji = s[(i + 1) % 3] * s[(i + 2) % 3]          # dJ/ds_i
        psi[i] = 2.0 * s[i] * f1 + g1 * Ji
        for j in range(3):
            Jj = s[(j + 1) % 3] * s[(j + 2) % 3]
            H[i, j] = 4.0 * f2 * s[i] * s[j] + lam * Ji * Jj
            if i == j:
                H[i, j] += 2.0 * f1
            else:
                H[i, j] += g1 * s[3 - i - j]          # d2J/ds_i ds_j = the third stretch
    for k in range(3):                                 # closed forms: no division by s_i -+ s_j
        pairs[k, 0] = 2.0 * f1 - g1 * s[k]
        pairs[k, 1] = 2.0 * f1 + g1 * s[k]
    return W


@_inline
def _fibre(Ef, F, a, P, fa):
    """The tension-only fibre term (module docstring) at F for unit direction a: adds its stress to P,
    F a into fa (3,); returns (W_f, c_1 = E_f / 2 (I_4 - 1), or 0 where the fibre is slack)."""
    i4 = 0.0
    for r in range(3):
        fa[r] = F[r, 0] * a[0] + F[r, 1] * a[1] + F[r, 2] * a[2]
        i4 += fa[r] * fa[r]
    if i4 <= 1.0:
        return 0.0, 0.0
    c1 = 0.5 * Ef * (i4 - 1.0)
    for r in range(3):
        for c in range(3):
            P[r, c] += c1 * fa[r] * a[c]
    return 0.125 * Ef * (i4 - 1.0) ** 2, c1


@_inline
def _rotated_stretch(R, F, S):
    """S = sym(R^T F) (3, 3)."""
    for r in range(3):
        for c in range(3):
            S[r, c] = R[0, r] * F[0, c] + R[1, r] * F[1, c] + R[2, r] * F[2, c]
    for r in range(3):
        for c in range(r + 1, 3):
            m = 0.5 * (S[r, c] + S[c, r])
            S[r, c] = m
            S[c, r] = m


@_inline
def _corotational(p, R, S, P):
    """The COROTATIONAL law without an eigen-solve: with S = sym(R^T F) (given; overwritten with the stress
    sigma), P = R sigma, sigma = 2 mu (S - I) + lambda tr(S - I) I. Returns W."""
    mu, lam = p[1], p[4]
    t = S[0, 0] + S[1, 1] + S[2, 2] - 3.0
    W = 0.5 * lam * t * t
    for r in range(3):
        S[r, r] -= 1.0
    for r in range(3):
        for c in range(3):
            W += mu * S[r, c] * S[r, c]
            S[r, c] *= 2.0 * mu
        S[r, r] += lam * t
    for r in range(3):
        for c in range(3):
            P[r, c] = R[r, 0] * S[0, c] + R[r, 1] * S[1, c] + R[r, 2] * S[2, c]
    return W


@_jit
def response(p, F, R, a, P, state, warm, w, Q, H, B, pairs, psi):
    """Energy density W(F) (J/m^3) of one element; its first Piola stress into P (3, 3) and, into state
    (N_STATE,), what `tangent_product` needs. R (3, 3): the polar rotation of F (R^T F symmetric, det R = 1);
    a (3,): unit fibre direction (zeros: no fibres); warm: state holds this element's previous response,
    whose eigenvectors start the eigen-solve. w, Q, H, B, pairs, psi: scratch (3,), (3,3) x 3, (3,2), (3,)."""
    _rotated_stretch(R, F, H)                          # S = sym(R^T F) = V diag(s) V^T;  U = R V
    if int(p[0]) == COROTATIONAL:                      # the state keeps R, mu and lambda
        W = _corotational(p, R, H, P)
        for r in range(3):
            for c in range(3):
                state[3 * r + c] = R[r, c]
        state[18] = p[1]
        state[19] = p[4]
        state[_LAW] = COROTATIONAL
    else:
        for r in range(3):
            for c in range(3):
                Q[r, c] = state[9 + 3 * r + c] if warm else (1.0 if r == c else 0.0)
        _sym_eig3(H, w, Q, B)
        s = w
        W = _isotropic(p, s, psi, H, pairs)       # overwrites H with the stretch block; s (= w) is read first
        for r in range(3):
            for c in range(3):
                u = R[r, 0] * Q[0, c] + R[r, 1] * Q[1, c] + R[r, 2] * Q[2, c]
                state[3 * r + c] = u                   # U
                state[9 + 3 * r + c] = Q[r, c]         # V
        for r in range(3):                             # P = U diag(psi) V^T
            for c in range(3):
                acc = 0.0
                for k in range(3):
                    acc += state[3 * r + k] * psi[k] * Q[c, k]
                P[r, c] = acc
        _clamp_psd3(H, psi, Q, B)                  # psi, Q: free again (P and V are written)
        for r in range(3):
            for c in range(3):
                state[18 + 3 * r + c] = H[r, c]
        for k in range(3):
            state[27 + 2 * k] = max(pairs[k, 0], 0.0)
            state[28 + 2 * k] = max(pairs[k, 1], 0.0)
        state[_LAW] = YEOH
    # fibres
    Ef = p[5]
    state[33] = 0.0
    state[34] = 0.0
    if Ef == 0.0:
        return W
    Wf, c1 = _fibre(Ef, F, a, P, state[35:38])
    if c1 > 0.0:
        state[33] = c1
        state[34] = Ef
    return W + Wf


@_inline
def stress(p, F, R, a, P, S, fa):
    """Energy density W(F) (J/m^3) of one element and its first Piola stress into P (3, 3), without the
    tangent state of `response` (the same law; a stress alone needs no eigen-solve: the YEOH law in its
    invariants, P = 2 f'(I_C) F + g'(J) cof F; COROTATIONAL on the polar rotation R (3, 3) of F, given).
    a (3,): unit fibre direction (zeros: none). S (3, 3), fa (3,): scratch."""
    if int(p[0]) == COROTATIONAL:
        _rotated_stretch(R, F, S)
        W = _corotational(p, R, S, P)
    else:
        S[0, 0] = F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]       # cof F
        S[0, 1] = F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]
        S[0, 2] = F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]
        S[1, 0] = F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]
        S[1, 1] = F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]
        S[1, 2] = F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]
        S[2, 0] = F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]
        S[2, 1] = F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]
        S[2, 2] = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
        I_C, J = 0.0, F[0, 0] * S[0, 0] + F[0, 1] * S[0, 1] + F[0, 2] * S[0, 2]
        for r in range(3):
            for c in range(3):
                I_C += F[r, c] * F[r, c]
        W, f1, _, g1 = _yeoh(p, I_C, J)
        for r in range(3):
            for c in range(3):
                P[r, c] = 2.0 * f1 * F[r, c] + g1 * S[r, c]
    if p[5] != 0.0:
        W += _fibre(p[5], F, a, P, fa)[0]
    return W


@_jit
def _corotational_product(state, G, dP, T):
    """dP = R (2 mu sym(R^T G) + lambda tr(R^T G) I): SOFA's corotational stiffness, rotation held fixed."""
    mu, lam = state[18], state[19]
    for r in range(3):
        for c in range(3):
            T[r, c] = state[r] * G[0, c] + state[3 + r] * G[1, c] + state[6 + r] * G[2, c]     # R^T G
    tr = lam * (T[0, 0] + T[1, 1] + T[2, 2])
    for r in range(3):
        for c in range(r, 3):
            m = mu * (T[r, c] + T[c, r])
            T[r, c] = m
            T[c, r] = m
        T[r, r] += tr
    for r in range(3):
        for c in range(3):
            dP[r, c] = state[3 * r] * T[0, c] + state[3 * r + 1] * T[1, c] + state[3 * r + 2] * T[2, c]


@_jit
def _svd_frame_product(state, G, dP, T):
    """dP = U H(U^T G V) V^T: the clamped Hessian in the SVD frame (module docstring)."""
    # G^ = U^T G V
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(3):
                acc += G[r, k] * state[9 + 3 * k + c]
            T[r, c] = acc                               # G V
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(3):
                acc += state[3 * k + r] * T[k, c]
            dP[r, c] = acc                              # U^T G V
    # the Hessian in the SVD frame
    d0, d1, d2 = dP[0, 0], dP[1, 1], dP[2, 2]
    for i in range(3):
        T[i, i] = state[18 + 3 * i] * d0 + state[19 + 3 * i] * d1 + state[20 + 3 * i] * d2
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        sym = 0.5 * (dP[i, j] + dP[j, i])
        anti = 0.5 * (dP[i, j] - dP[j, i])
        T[i, j] = state[27 + 2 * k] * sym + state[28 + 2 * k] * anti
        T[j, i] = state[27 + 2 * k] * sym - state[28 + 2 * k] * anti
    # dP = U T V^T
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(3):
                acc += T[r, k] * state[9 + 3 * c + k]
            dP[r, c] = acc                              # T V^T (stored in dP temporarily)
    for r in range(3):
        for c in range(3):
            T[r, c] = dP[r, c]
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(3):
                acc += state[3 * r + k] * T[k, c]
            dP[r, c] = acc


@_jit
def tangent_product(state, a, G, dP, T):
    """dP (3, 3) = the clamped tangent of the last `response` (its state) applied to dF = G (3, 3).
    T: 3x3 scratch."""
    if state[_LAW] == COROTATIONAL:
        _corotational_product(state, G, dP, T)
    else:
        _svd_frame_product(state, G, dP, T)
    c1, c2 = state[33], state[34]
    if c2 > 0.0:                                        # c1 (G a) a^T + c2 ((F a) . (G a)) (F a) a^T
        ga0 = G[0, 0] * a[0] + G[0, 1] * a[1] + G[0, 2] * a[2]
        ga1 = G[1, 0] * a[0] + G[1, 1] * a[1] + G[1, 2] * a[2]
        ga2 = G[2, 0] * a[0] + G[2, 1] * a[1] + G[2, 2] * a[2]
        proj = c2 * (state[35] * ga0 + state[36] * ga1 + state[37] * ga2)
        for c in range(3):
            dP[0, c] += (c1 * ga0 + proj * state[35]) * a[c]
            dP[1, c] += (c1 * ga1 + proj * state[36]) * a[c]
            dP[2, c] += (c1 * ga2 + proj * state[37]) * a[c]


@_jit
def tangent_matrix(state, a, E, D, dP, T):
    """The clamped tangent of the last `response` (its state) as a 9 x 9 matrix into E: E[row, col] =
    dP_row for dF = e_col (row-major 3 x 3 indices), by `tangent_product` on the nine unit dF. D, dP, T (3, 3):
    scratch."""
    for i in range(3):
        for j in range(3):
            D[i, j] = 0.0
    for col in range(9):
        D[col // 3, col % 3] = 1.0
        tangent_product(state, a, D, dP, T)
        D[col // 3, col % 3] = 0.0
        for row in range(9):
            E[row, col] = dP[row // 3, row % 3]


@_jit
def tangent_form(state, a, G, Y, HY, D, dP, T, E):
    """The clamped tangent of the last `response` (its state) as a quadratic form on r directions at once:
    for G (9, r) whose column k is a dF_k (row-major), Y and HY (9, r) such that sum_i Y[i, k] HY[i, m] =
    dF_k : (dP/dF) dF_m, the reduced tangent's block of one cell (`softfd_sim.reduced_kernels`).

    YEOH without a taut fibre, in the SVD frame (module docstring): with G^_k = U^T dF_k V, Y holds its
    diagonal (3 rows) and, per pair (i, j), sym = (G^_ij + G^_ji) / 2 and anti = (G^_ij - G^_ji) / 2;
    HY the stretch block times the diagonal and 2 lambda times sym and anti (the pair's shear and twist
    eigenvalues): about half the products of applying `tangent_product` to nine unit dF, and loops over the
    r directions that vectorise. Otherwise (COROTATIONAL, or a taut fibre): Y = G and HY = (dP/dF) G from
    `tangent_product`'s nine columns. D, dP, T (3, 3), E (9, 9): scratch."""
    r = G.shape[1]
    if state[_LAW] == COROTATIONAL or state[34] > 0.0:
        tangent_matrix(state, a, E, D, dP, T)
        for row in range(9):
            for k in range(r):
                Y[row, k] = G[row, k]
                HY[row, k] = 0.0
            for col in range(9):
                e = E[row, col]
                for k in range(r):
                    HY[row, k] += e * G[col, k]
        return
    # HY as scratch: rows 3 i + b hold (dF V)_ib, then Y rows 3 a + b hold (U^T dF V)_ab
    for i in range(3):
        for b in range(3):
            v0, v1, v2 = state[9 + b], state[12 + b], state[15 + b]          # V[:, b]
            for k in range(r):
                HY[3 * i + b, k] = G[3 * i, k] * v0 + G[3 * i + 1, k] * v1 + G[3 * i + 2, k] * v2
    for a_ in range(3):
        u0, u1, u2 = state[a_], state[3 + a_], state[6 + a_]                  # U[:, a]
        for b in range(3):
            for k in range(r):
                Y[3 * a_ + b, k] = u0 * HY[b, k] + u1 * HY[3 + b, k] + u2 * HY[6 + b, k]
    # Y -> (diagonal, sym, anti) in place: rows 0-2 the diagonal, 3-5 sym of pair p, 6-8 anti of pair p
    for k in range(r):
        g00, g01, g02 = Y[0, k], Y[1, k], Y[2, k]
        g10, g11, g12 = Y[3, k], Y[4, k], Y[5, k]
        g20, g21, g22 = Y[6, k], Y[7, k], Y[8, k]
        Y[0, k], Y[1, k], Y[2, k] = g00, g11, g22
        Y[3, k], Y[6, k] = 0.5 * (g12 + g21), 0.5 * (g12 - g21)             # pair 0: (i, j) = (1, 2)
        Y[4, k], Y[7, k] = 0.5 * (g20 + g02), 0.5 * (g20 - g02)             # pair 1: (2, 0)
        Y[5, k], Y[8, k] = 0.5 * (g01 + g10), 0.5 * (g01 - g10)             # pair 2: (0, 1)
    for i in range(3):
        h0, h1, h2 = state[18 + 3 * i], state[19 + 3 * i], state[20 + 3 * i]
        ls, la = 2.0 * state[27 + 2 * i], 2.0 * state[28 + 2 * i]
        for k in range(r):
            HY[i, k] = h0 * Y[0, k] + h1 * Y[1, k] + h2 * Y[2, k]
            HY[3 + i, k] = ls * Y[3 + i, k]
            HY[6 + i, k] = la * Y[6 + i, k]


# --- the material objects ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Material:
    """A constitutive law and its parameters (SI); subclasses say which. ``fibre_modulus`` E_f (Pa):
    the tension-only fibres' small-strain modulus along each element's fibre direction (0: none)."""

    fibre_modulus: float = 0.0

    def params(self) -> np.ndarray:
        """The kernels' parameter row (N_PARAMS,)."""
        raise NotImplementedError

    @property
    def shear_modulus(self) -> float:
        """Small-strain shear modulus mu, Pa."""
        raise NotImplementedError

    def evaluate(self, F, fibre=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(W, P, state) for deformation gradients F (..., 3, 3): energy densities (...), J/m^3, first Piola
        stresses (..., 3, 3), Pa, and the tangent state (..., N_STATE). ``fibre``: unit directions (..., 3)."""
        F = np.asarray(F, float)
        shape = F.shape[:-2]
        Fs = np.ascontiguousarray(F.reshape(-1, 3, 3))
        a = np.zeros((len(Fs), 3)) if fibre is None else np.ascontiguousarray(
            np.broadcast_to(np.asarray(fibre, float), shape + (3,)).reshape(-1, 3))
        W, P, state = evaluate_elements(np.tile(self.params(), (len(Fs), 1)), Fs, a)
        return W.reshape(shape), P.reshape(shape + (3, 3)), state.reshape(shape + (N_STATE,))

    def energy_density(self, F, fibre=None) -> np.ndarray:
        """W(F), J/m^3, for F (..., 3, 3)."""
        return self.evaluate(F, fibre)[0]

    def first_piola(self, F, fibre=None) -> np.ndarray:
        """P(F) = dW/dF, Pa, (..., 3, 3)."""
        return self.evaluate(F, fibre)[1]

    def tangent(self, F, fibre=None) -> np.ndarray:
        """The clamped tangent dP/dF (..., 3, 3, 3, 3), Pa: dP_ij = T_ijkl dF_kl."""
        F = np.asarray(F, float)
        shape = F.shape[:-2]
        _, _, state = self.evaluate(F, fibre)
        a = np.zeros(shape + (3,)) if fibre is None else np.broadcast_to(np.asarray(fibre, float), shape + (3,))
        return tangents(np.ascontiguousarray(state.reshape(-1, N_STATE)),
                        np.ascontiguousarray(a.reshape(-1, 3))).reshape(shape + (3, 3, 3, 3))


@dataclass(frozen=True)
class Yeoh(Material):
    """Yeoh silicone, W = sum_k C_k (I_C - 3)^k + the stable volumetric term (module docstring).

    c1, c2, c3 : Yeoh coefficients C_10, C_20, C_30, Pa (Neo-Hookean: c2 = c3 = 0, mu = 2 c1).
    bulk : small-strain bulk modulus kappa, Pa (kappa / mu = 2 (1 + nu) / (3 (1 - 2 nu))).
    """

    c1: float = 0.0
    c2: float = 0.0
    c3: float = 0.0
    bulk: float = 0.0

    def __post_init__(self):
        if not (self.c1 > 0 and self.bulk > 0 and self.fibre_modulus >= 0
                and np.all(np.isfinite([self.c2, self.c3]))):
            raise ValueError(f'need C_10 > 0, a bulk modulus > 0 and a fibre modulus >= 0: {self}')

    @classmethod
    def neo_hookean(cls, shear: float, poisson: float, fibre_modulus: float = 0.0) -> 'Yeoh':
        """Neo-Hookean of small-strain shear modulus mu (Pa) and Poisson's ratio nu."""
        return cls(c1=shear / 2, bulk=bulk_modulus(shear, poisson), fibre_modulus=fibre_modulus)

    @property
    def shear_modulus(self) -> float:
        return 2.0 * self.c1

    def params(self) -> np.ndarray:
        lam = self.bulk + self.shear_modulus / 3.0 - 8.0 * self.c2
        return np.array([YEOH, self.c1, self.c2, self.c3, lam, self.fibre_modulus])


@dataclass(frozen=True)
class CorotationalLinear(Material):
    """Linear material on the corotated strain (Young's modulus E, Pa, Poisson's ratio nu)."""

    young: float = 0.0
    poisson: float = 0.0

    def __post_init__(self):
        if not (self.young > 0 and -1 < self.poisson < 0.5 and self.fibre_modulus >= 0):
            raise ValueError(f'need Young modulus > 0, -1 < Poisson ratio < 0.5, fibre modulus >= 0: {self}')

    @property
    def shear_modulus(self) -> float:
        return self.young / (2 * (1 + self.poisson))

    def params(self) -> np.ndarray:
        lam = self.young * self.poisson / ((1 + self.poisson) * (1 - 2 * self.poisson))
        return np.array([COROTATIONAL, self.shear_modulus, 0.0, 0.0, lam, self.fibre_modulus])


def bulk_modulus(shear: float, poisson: float) -> float:
    """kappa = 2 mu (1 + nu) / (3 (1 - 2 nu)), Pa."""
    if not (shear > 0 and -1 < poisson < 0.5):
        raise ValueError(f'need shear modulus > 0 and -1 < Poisson ratio < 0.5, got {shear}, {poisson}')
    return 2 * shear * (1 + poisson) / (3 * (1 - 2 * poisson))


@numba.njit(cache=True)
def evaluate_elements(params, F, fibre):
    """(W (n,), P (n, 3, 3), state (n, N_STATE)) of n deformation gradients F (n, 3, 3), each with its own
    material row params (n, N_PARAMS) and fibre direction (n, 3); polar rotations found from scratch."""
    n = F.shape[0]
    W = np.empty(n)
    P = np.empty((n, 3, 3))
    state = np.empty((n, N_STATE))
    R, A, Q, H, B = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    w, psi, pairs, q = np.empty(3), np.empty(3), np.empty((3, 2)), np.empty(4)
    for e in range(n):
        q[0], q[1], q[2], q[3] = 1.0, 0.0, 0.0, 0.0
        extract_rotation(F[e], q, R, A, 200, 1e-14)     # cold start: more iterations than the kernels'
        W[e] = response(params[e], F[e], R, fibre[e], P[e], state[e], False, w, Q, H, B, pairs, psi)
    return W, P, state


@numba.njit(cache=True)
def tangents(state, a):
    """The clamped tangents (n, 3, 3, 3, 3) of n tangent states (n, N_STATE), fibre directions a (n, 3)."""
    n = state.shape[0]
    out = np.empty((n, 9, 9))
    G, dP, T = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for e in range(n):
        tangent_matrix(state[e], a[e], out[e], G, dP, T)
    return out.reshape(n, 3, 3, 3, 3)
