"""Adaptive RBF NN identifiers by deterministic learning (paper eqs. 15-18, Section IV-B, IV-C).

State feedback (eq. 15), NN input x = x_r:

    x_hat' = K (x_hat - x) + W1^T S(x) + W2^T S(x) u,
    W1'    = -Gamma S(x) (x_hat - x)^T P - Gamma sigma W1,
    W2'    = -Gamma S(x) u (x_hat - x)^T P - Gamma sigma W2,

with x_hat, x in R^r, u in R^m. Output feedback (eqs. 17-18) is the same
identifier fed with the high-gain observer's estimate x_check
(`HighGainObserver`) instead of x. g_r(x) in R^(r x m) is learned entrywise,
g_r(x)[:, j] ~ W2[:, :, j]^T S(x): W1 is (N, r), W2 is (N, r, m), stored
together, one row of r (1 + m) numbers per node (`RBFIdentifier.Ws`), so
a step streams each active node's weights once and its loops vectorise. K, P,
Gamma, sigma are scalars (times the identity), the paper's values by default:
K = -1.5, P = 1, Gamma = 1.5, sigma = 0.001.

Cost per step is O(active nodes) (`rbf_lattice`), the sigma-modification of
every weight included: the decay term is linear and the same for all
weights, so W = alpha(t) W_s with a shared scale alpha(t) = exp(-Gamma sigma t)
integrated exactly, and only the weights of the active nodes are touched (the
S-term, forward Euler). The constant weights of eq. (16),
W_bar = (1 / (t2 - t1)) int_{t1}^{t2} W dt, are accumulated the same lazy way:
a node's integral is brought up to date only when its weights change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from softfd_identify.rbf_lattice import RBFLattice


@dataclass(frozen=True)
class IdentifierParams:
    K: float = -1.5
    P: float = 1.0
    gamma: float = 1.5
    sigma: float = 0.001
    dt: float = 0.01

    def __post_init__(self):
        if not (self.K < 0 and self.P > 0 and self.gamma > 0 and self.sigma >= 0 and self.dt > 0):
            raise ValueError(f'identifier needs K < 0, P > 0, Gamma > 0, sigma >= 0, dt > 0: {self}')


@numba.njit(cache=True, nogil=True)
def _step_weights(idx, s, W, e, u, c, averaging, I, A_at, A_now, out, v, reached, f_gu):
    """One pass over the active nodes, each node's weights one row W[i] = [W1[i] (r); W2[i] (r*m)]:
    the network output with the current weights, out = sum_i s_i W[i], then the S-terms of eq. (15),
    W[i] -= c s_i v with v = [e; e (x) u], a node's weight integral brought up to date first; marks
    the nodes reached; f_gu = W1^T S + (W2^T S) u (unscaled). One contiguous row per node and no
    inner reductions: the row loops vectorise."""
    r, m = e.shape[0], u.shape[0]
    width = W.shape[1]
    for k in range(r):
        v[k] = e[k]
        for j in range(m):
            v[r + k * m + j] = e[k] * u[j]
    out[:] = 0.0
    for a in range(idx.shape[0]):
        i, si = idx[a], s[a]
        row = W[i]
        if averaging:
            dA = A_now - A_at[i]
            acc = I[i]
            for k in range(width):
                acc[k] += row[k] * dA
            A_at[i] = A_now
        step = c * si
        for k in range(width):
            out[k] += si * row[k]
            row[k] -= step * v[k]
        reached[i] = True
    for k in range(r):
        total = out[k]
        for j in range(m):
            total += out[r + k * m + j] * u[j]
        f_gu[k] = total


class RBFIdentifier:
    """The identifier of eq. (15) (or (18), fed x_check) on an `RBFLattice`.

    Parameters
    ----------
    lattice : the network's lattice (dim = r).
    m : number of inputs.
    to_lattice : maps a state x (r,) to the lattice input z (the basis's normalisation).
    """

    def __init__(self, lattice: RBFLattice, m: int, params: IdentifierParams = IdentifierParams(),
                 to_lattice=lambda x: x):
        self.lattice, self.params, self.to_lattice = lattice, params, to_lattice
        self.r, self.m = lattice.spec.dim, m
        N = lattice.spec.n_nodes
        self.Ws = np.zeros((N, self.r * (1 + m)))   # per node [W1 (r); W2 (r x m, row-major)], scaled by alpha
        self.reached = np.zeros(N, bool)       # nodes training has touched (the model keeps only these)
        self.alpha = 1.0
        self.A = 0.0                           # integral of alpha over the averaging window
        self.averaging = False
        self._I = self._A_at = None
        self.t_avg = 0.0
        self.x_hat = np.zeros(self.r)
        self._out, self._v, self._f_gu = np.zeros(self.r * (1 + m)), np.zeros(self.r * (1 + m)), np.zeros(self.r)
        self._c = params.gamma * params.dt * params.P
        self._no_A = np.zeros(1)
        self._decay = np.exp(-params.gamma * params.sigma * params.dt)
        lam = params.gamma * params.sigma
        self._alpha_integral = (1 - self._decay) / lam if lam > 0 else params.dt   # int of alpha / alpha over dt

    @property
    def W1s(self) -> np.ndarray:
        """(N, r) view of the scaled W1 (W1 = alpha W1s)."""
        return self.Ws[:, :self.r]

    @property
    def W2s(self) -> np.ndarray:
        """(N, r, m) view of the scaled W2."""
        return self.Ws[:, self.r:].reshape(-1, self.r, self.m)

    @property
    def W1(self) -> np.ndarray:
        return self.alpha * self.W1s

    @property
    def W2(self) -> np.ndarray:
        return self.alpha * self.W2s

    def reset(self, x0: np.ndarray) -> None:
        """Start the estimate at x0 (weights kept)."""
        self.x_hat = np.asarray(x0, float).copy()

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Advance one dt with NN input x (r,) (x_r, or x_check) and input u (m,); returns x_hat."""
        p = self.params
        x, u = np.asarray(x, float), np.ascontiguousarray(u, float)
        idx, s = self.lattice.active(self.to_lattice(x))
        e = self.x_hat - x
        averaging = self.averaging
        _step_weights(idx, s, self.Ws, e, u, self._c / self.alpha, averaging, self._I if averaging else self.Ws,
                      self._A_at if averaging else self._no_A, self.A, self._out, self._v, self.reached, self._f_gu)
        self.x_hat = self.x_hat + p.dt * (p.K * e + self.alpha * self._f_gu)
        x_hat = self.x_hat
        if self.averaging:
            self.A += self.alpha * self._alpha_integral
            self.t_avg += p.dt
        self.alpha *= self._decay
        if self.alpha < 1e-200:                 # renormalise (after ~3e5 s at the paper's Gamma sigma)
            self._renormalise()
        return x_hat

    def _renormalise(self) -> None:
        if self.averaging:
            self._flush()
        self.Ws *= self.alpha                   # the integrals are in true units already
        self.alpha = 1.0

    def _flush(self) -> None:
        self._I += self.Ws * (self.A - self._A_at)[:, None]
        self._A_at[:] = self.A

    def start_averaging(self) -> None:
        """Begin the window [t1, t2] of eq. (16) now."""
        N = self.lattice.spec.n_nodes
        self._I = np.zeros_like(self.Ws)
        self._A_at = np.zeros(N)
        self.A, self.t_avg, self.averaging = 0.0, 0.0, True

    def constant_weights(self) -> tuple[np.ndarray, np.ndarray]:
        """(W1_bar, W2_bar): the time averages of the weights over the window so far (eq. 16)."""
        if not self.averaging or self.t_avg <= 0:
            raise RuntimeError('start_averaging() and step() first: no averaging window yet')
        self._flush()
        W_bar = self._I / self.t_avg
        return W_bar[:, :self.r], W_bar[:, self.r:].reshape(-1, self.r, self.m)


class HighGainObserver:
    """x_check' = K_h (C_r x_check - (y - y_ref)), K_h = -gain C_r^-1 (eq. 17; the paper: gain 20).

    With K_h C_r = -gain I the observer relaxes to x* = C_r^-1 (y - y_ref) at
    rate ``gain``; for y held over a step it is integrated exactly:
    x_check <- x* + (x_check - x*) exp(-gain dt). Needs rank C_r = r (Remark 1).
    """

    def __init__(self, C_r: np.ndarray, y_ref: np.ndarray, gain: float = 20.0, dt: float = 0.01):
        C_r = np.asarray(C_r, float)
        if C_r.shape[0] != C_r.shape[1] or np.linalg.matrix_rank(C_r) < C_r.shape[1]:
            raise ValueError(f'the high-gain observer needs a square, full-rank C_r (Remark 1); '
                             f'got {C_r.shape} of rank {np.linalg.matrix_rank(C_r)}')
        if not (gain > 0 and dt > 0):
            raise ValueError('observer gain and dt must be > 0')
        self.C_inv, self.y_ref = np.linalg.inv(C_r), np.asarray(y_ref, float)
        self.K_h = -gain * self.C_inv
        self._decay = np.exp(-gain * dt)
        self.x_check = None

    def step(self, y: np.ndarray) -> np.ndarray:
        target = self.C_inv @ (np.asarray(y, float) - self.y_ref)
        self.x_check = target if self.x_check is None else target + (self.x_check - target) * self._decay
        return self.x_check
