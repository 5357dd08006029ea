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
Gamma, sigma are scalars (times the identity): the paper's K = -1.5, P = 1, sigma = 0.001, and
Gamma = 5 with the affine part (below) by default; `IdentifierParams.paper` gives the paper's case
(Gamma = 1.5, no affine part). Why: on the demo's prototype plant, held out (BENCHMARKS.md, issue #15),
the affine part halved the open-loop error on every position channel and Gamma = 5 with it halved the
observer-driven error again (Gamma 1.5, 5, 10 measured side by side).

The affine part (``IdentifierParams.affine``, issue #15; off: the paper's network): the regressor
S(x) is extended by the r + 1 global terms [z; 1], z the lattice input (x normalised onto [-1, 1]^r),
so that f_r(x) ~ W1^T S(z) + A1^T [z; 1] and g_r(x) ~ W2^T S(z) + A2^T [z; 1]. A1, A2 are r + 1 more
rows of the same weight array, updated by the same law (15) with the same Gamma, P and sigma and
averaged by the same eq. (16); only their regressor is not a Gaussian. The lattice's Gaussians are
local (they fall to zero a few eta from the orbit), so a network of them alone predicts f_r ~ 0
wherever the orbit did not dwell, and must build even a linear law bump by bump; the affine rows carry
the trunk's near-linear stiffness and damping everywhere and leave the nonlinear remainder to the
Gaussians (a linear model fitted to the same bags, `softfd_identify.baselines`, is a strong baseline).

Cost per step is O(active nodes) (`rbf_lattice`), the sigma-modification of
every weight included: the decay term is linear and the same for all
weights, so W = alpha(t) W_s with a shared scale alpha(t) = exp(-Gamma sigma t)
integrated exactly, and only the weights of the active nodes are touched (the
S-term, forward Euler). The constant weights of eq. (16),
W_bar = (1 / (t2 - t1)) int_{t1}^{t2} W dt, are accumulated the same lazy way:
a node's integral is brought up to date only when its weights change. The
Frobenius norms of W1, W2 (Fig. 6) follow from each step's sums in O(1).

`RBFIdentifier.run` advances a whole sequence in one compiled call; each
step's active nodes are shared among threads (docs/development.md: why).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from softfd_identify.rbf_lattice import LO, RBFLattice, factors, runs


@dataclass(frozen=True)
class IdentifierParams:
    """K (1/s, < 0), P, Gamma (learning rate), sigma (1/s, the sigma-modification), dt (s) of eq. (15);
    affine: the regressor S(z) extended by [z; 1] (module docstring)."""

    K: float = -1.5
    P: float = 1.0
    gamma: float = 5.0
    sigma: float = 0.001
    dt: float = 0.01
    affine: bool = True

    @classmethod
    def paper(cls, **changes) -> 'IdentifierParams':
        """The paper's identifier (Section IV-D2): Gamma = 1.5, the RBF network alone."""
        return cls(**{'gamma': 1.5, 'affine': False, **changes})

    def __post_init__(self):
        if not (self.K < 0 and self.P > 0 and self.gamma > 0 and self.sigma >= 0 and self.dt > 0):
            raise ValueError(f'identifier needs K < 0, P > 0, Gamma > 0, sigma >= 0, dt > 0: {self}')


# alpha is brought back to 1 (the weights rescaled) when it falls below this: a difference of A,
# the integral of alpha, keeps 12 digits (after 6100 s at the paper's Gamma sigma; a pass over the weights)
RENORMALISE_BELOW = 1e-4


@numba.njit(cache=True, nogil=True)
def _rows(z, a, g, lo, spacing, a_max, part, parts, buffers, Ws, v, cs, averaging, I, A_at, A_now, reached, out):
    """One thread's share of a step, the active nodes with k_0 = part (mod parts). For each, with
    its weight row W[i] = [W1[i] (r); W2[i] (r m)]: the integral of eq. (16) brought up to date, the
    output sum_i s_i W[i] with the weights before the step, then the S-term of eq. (15),
    W[i] -= cs s_i v with v = [e; e (x) u]; marks the node reached. Writes out[:width] = that
    sum and out[width] = sum_i s_i^2."""
    base, first, last, product = buffers
    count = runs(z, a, g, lo, spacing, a_max, part, parts, base, first, last, product)
    width = Ws.shape[1]
    acc = np.zeros(width)
    s_sq = 0.0
    g_last = g[g.shape[0] - 1]
    for q in range(count):
        for j in range(first[q], last[q] + 1):
            i = base[q] + j
            si = product[q] * g_last[j]
            if averaging:
                _integrate(I, A_at, Ws, i, A_now)
            _update_row(Ws[i], si, cs, v, acc)
            s_sq += si * si
            reached[i] = True
    out[:width] = acc
    out[width] = s_sq


@numba.njit(cache=True, nogil=True)
def _integrate(I, A_at, Ws, i, A):
    """Row i's integral of eq. (16) brought up to A (its weights W = alpha Ws unchanged since A_at[i])."""
    dA = A - A_at[i]
    for k in range(Ws.shape[1]):
        I[i, k] += Ws[i, k] * dA
    A_at[i] = A


@numba.njit(cache=True, nogil=True)
def _update_row(row, phi, cs, v, acc):
    """One regressor's row of eq. (15)'s weights: acc += phi W[i] (the output, weights before the step),
    then W[i] -= cs phi v."""
    step = cs * phi
    for k in range(row.shape[0]):
        acc[k] += phi * row[k]
        row[k] -= step * v[k]


@numba.njit(cache=True, nogil=True, parallel=True)
def _run(Z, X, U, x_hat, Ws, reached, I, A_at, state, norms_sq, work, lattice, K, dt, c, decay, alpha_integral,
         averaging, X_hat, norms_out):
    """Eq. (15) over a sequence: NN inputs X (T, r) at lattice points Z (T, r), inputs U (T, m); x_hat
    (r,) advanced in place, X_hat (T, r) its values after each step. state = [alpha, A, t_avg] (the
    shared weight scale, the integral of alpha and the time in the averaging window), norms_sq =
    [|W1s|^2, |W2s|^2] kept up to date exactly from the step's sums (no pass over all weights),
    norms_out (T, 2) their values. The active nodes are shared among ``threads`` threads by the
    first lattice index's residue; their partial outputs are added in a fixed order (deterministic)."""
    lo, spacing, inv_eta2, a_max = lattice
    a, g, outs, bases, firsts, lasts, products = work
    threads = outs.shape[0]
    T, r = X.shape
    m, width = U.shape[1], Ws.shape[1]
    n_lattice = reached.shape[0]
    e, v = np.empty(r), np.empty(width)
    alpha, A, t_avg = state[0], state[1], state[2]
    for t in range(T):
        z = Z[t]
        factors(z, lo, spacing, inv_eta2, a, g)
        u = U[t]
        for k in range(r):
            e[k] = x_hat[k] - X[t, k]
            v[k] = e[k]
            for j in range(m):
                v[r + k * m + j] = e[k] * u[j]
        cs = c / alpha
        for p in numba.prange(threads):
            _rows(z, a, g, lo, spacing, a_max, p, threads, (bases[p], firsts[p], lasts[p], products[p]), Ws, v,
                  cs, averaging, I, A_at, A, reached, outs[p])
        out = outs[0, :width + 1].copy()
        for p in range(1, threads):
            out += outs[p, :width + 1]
        for j in range(Ws.shape[0] - n_lattice):      # the affine regressors [z; 1], rows after the lattice's
            i = n_lattice + j
            if averaging:
                _integrate(I, A_at, Ws, i, A)
            phi = z[j] if j < r else 1.0
            _update_row(Ws[i], phi, cs, v, out)
            out[width] += phi * phi
        # |W - cs s v^T|^2 - |W|^2 = -2 cs (out . v) + cs^2 |v|^2 sum s_i^2, over W1's and W2's columns
        for part in range(2):
            dot, vv = 0.0, 0.0
            for k in range(part * r, r if part == 0 else width):
                dot += out[k] * v[k]
                vv += v[k] * v[k]
            norms_sq[part] += -2.0 * cs * dot + cs * cs * vv * out[width]
        for k in range(r):
            f_gu = out[k]
            for j in range(m):
                f_gu += out[r + k * m + j] * u[j]
            x_hat[k] += dt * (K * e[k] + alpha * f_gu)
            X_hat[t, k] = x_hat[k]
        if averaging:
            A += alpha * alpha_integral
            t_avg += dt
        alpha *= decay
        if alpha < RENORMALISE_BELOW:
            if averaging:                  # every integral brought up to date, then A restarts at 0
                for i in range(Ws.shape[0]):
                    _integrate(I, A_at, Ws, i, A)
                    A_at[i] = 0.0
                A = 0.0
            Ws *= alpha
            alpha = 1.0
            norms_sq[0] = np.sum(Ws[:, :r] ** 2)      # and the tracked norms made exact again
            norms_sq[1] = np.sum(Ws[:, r:] ** 2)
        norms_out[t, 0] = alpha * np.sqrt(max(norms_sq[0], 0.0))
        norms_out[t, 1] = alpha * np.sqrt(max(norms_sq[1], 0.0))
    state[0], state[1], state[2] = alpha, A, t_avg


class RBFIdentifier:
    """The identifier of eq. (15) (or (18), fed x_check) on an `RBFLattice`.

    Parameters
    ----------
    lattice : the network's lattice (dim = r).
    m : number of inputs.
    params : K, P, Gamma, sigma, dt.
    to_lattice : maps states x (..., r) to lattice inputs z (the basis's normalisation).
    threads : threads sharing the active nodes of a step (default 1; 0: numba's, i.e. every core).
        Every step is a parallel region that ends when the slowest thread is done, so more threads
        pay only on cores nobody else wants: beside one busy process two threads made each step wait
        for a descheduled thread (a test ran >20x slower), hence 1 by default, as scikit-learn's
        n_jobs. A run is reproducible for a given count; different counts agree to rounding (the
        threads' sums are added in their order).
    """

    def __init__(self, lattice: RBFLattice, m: int, params: IdentifierParams = IdentifierParams(),
                 to_lattice=lambda x: x, threads: int = 1):
        self.lattice, self.params, self.to_lattice = lattice, params, to_lattice
        self.r, self.m = lattice.spec.dim, m
        self.threads = numba.get_num_threads() if threads == 0 else int(threads)
        if self.threads < 1:
            raise ValueError(f'threads must be >= 1 (0: every core), got {threads}')
        N = lattice.spec.n_nodes
        self.n_affine = self.r + 1 if params.affine else 0
        # per node [W1 (r); W2 (r x m, row-major)], scaled by alpha; then the affine regressors' rows
        self.Ws = np.zeros((N + self.n_affine, self.r * (1 + m)))
        self.reached = np.zeros(N, bool)       # nodes training has touched (the model keeps only these)
        self._state = np.array([1.0, 0.0, 0.0])   # alpha, A = int alpha dt over the window, t_avg
        self._norms_sq = np.zeros(2)           # |W1s|^2, |W2s|^2
        self.averaging = False
        self._I = self._A_at = None
        self.x_hat = np.zeros(self.r)
        decay = np.exp(-params.gamma * params.sigma * params.dt)
        lam = params.gamma * params.sigma
        spec = lattice.spec
        a, g, *runs = lattice.run_buffers(self.threads)
        sums = np.zeros((self.threads, (self.Ws.shape[1] + 8) // 8 * 8))   # a thread's own cache lines
        self._work = (a, g, sums, *runs)
        self._constants = ((LO, spec.spacing, lattice.inv_eta2, lattice.a_max),
                           params.K, params.dt, params.gamma * params.dt * params.P, decay,
                           (1 - decay) / lam if lam > 0 else params.dt)   # int of alpha / alpha over dt

    @property
    def alpha(self) -> float:
        """The shared scale of the weights: W = alpha Ws (alpha(t) = exp(-Gamma sigma t), renormalised)."""
        return float(self._state[0])

    @property
    def t_avg(self) -> float:
        """Seconds in the averaging window so far."""
        return float(self._state[2])

    @property
    def W1s(self) -> np.ndarray:
        """(N, r) view of the scaled W1 (W1 = alpha W1s)."""
        return self.Ws[:self.lattice.spec.n_nodes, :self.r]

    @property
    def W2s(self) -> np.ndarray:
        """(N, r, m) view of the scaled W2."""
        return self.Ws[:self.lattice.spec.n_nodes, self.r:].reshape(-1, self.r, self.m)

    @property
    def W1(self) -> np.ndarray:
        return self.alpha * self.W1s

    @property
    def W2(self) -> np.ndarray:
        return self.alpha * self.W2s

    @property
    def weight_norms(self) -> tuple[float, float]:
        """(|W1|, |W2|) Frobenius norms over all N nodes (and the affine rows), tracked through the steps
        (Fig. 6)."""
        return tuple(self.alpha * float(np.sqrt(max(value, 0.0))) for value in self._norms_sq)

    def reset(self, x0: np.ndarray) -> None:
        """Start the estimate at x0 (weights kept)."""
        self.x_hat = np.asarray(x0, float).copy()

    def run(self, X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance len(X) steps of dt with NN inputs X (T, r) (x_r, or x_check) and inputs U (T, m).

        Returns (X_hat (T, r): x_hat after each step, norms (T, 2): |W1|, |W2| after each step).
        """
        X, U = np.ascontiguousarray(X, float), np.ascontiguousarray(U, float)
        if X.ndim != 2 or X.shape[1] != self.r or U.shape != (len(X), self.m):
            raise ValueError(f'need X (T, {self.r}) and U (T, {self.m}), got {X.shape} and {U.shape}')
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            raise ValueError('identifier inputs must be finite')
        Z = self.lattice.check_input(self.to_lattice(X))
        X_hat, norms = np.empty_like(X), np.empty((len(X), 2))
        averaging = self.averaging               # without the window, I and A_at stand in unused
        # the parallel regions use only this identifier's threads: with numba's whole pool, every step
        # of a one-thread identifier would still wait at a barrier for the pool's other (idle) threads
        pool = numba.get_num_threads()
        numba.set_num_threads(min(self.threads, numba.config.NUMBA_NUM_THREADS))
        try:
            _run(Z, X, U, self.x_hat, self.Ws, self.reached, self._I if averaging else self.Ws,
                 self._A_at if averaging else self._state, self._state, self._norms_sq, self._work,
                 *self._constants, averaging, X_hat, norms)
        finally:
            numba.set_num_threads(pool)
        return X_hat, norms

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Advance one dt with NN input x (r,) and input u (m,); returns x_hat (r,)."""
        return self.run(np.reshape(x, (1, -1)), np.reshape(u, (1, -1)))[0][0]

    def _flush(self) -> None:
        A = self._state[1]
        self._I += self.Ws * (A - self._A_at)[:, None]
        self._A_at[:] = A

    def start_averaging(self) -> None:
        """Begin the window [t1, t2] of eq. (16) now."""
        self._I = np.zeros_like(self.Ws)
        self._A_at = np.zeros(len(self.Ws))
        self._state[1:] = 0.0
        self.averaging = True

    def constant_weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(W1_bar (N, r), W2_bar (N, r, m), A1_bar (n_affine, r), A2_bar (n_affine, r, m)): the time
        averages of the lattice's and the affine regressors' weights over the window so far (eq. 16)."""
        if not self.averaging or self.t_avg <= 0:
            raise RuntimeError('start_averaging() and step() first: no averaging window yet')
        self._flush()
        W_bar = self._I / self.t_avg
        W1_bar, W2_bar = W_bar[:, :self.r], W_bar[:, self.r:].reshape(-1, self.r, self.m)
        N = self.lattice.spec.n_nodes
        return W1_bar[:N], W2_bar[:N], W1_bar[N:], W2_bar[N:]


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
