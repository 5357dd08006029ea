"""Gaussian RBF network on a regular lattice (paper eq. 7, Section IV-D2), evaluated locally.

Nodes c_i on the regular lattice of ``n_per_dim`` points per dimension over
[-1, 1]^dim (the paper: 9 per dimension in r = 6, N = 9^6 = 531441), all of
width eta (the paper: 0.25):

    s_i(z) = exp(-|z - c_i|^2 / eta^2) = prod_d exp(-(z_d - c_i,d)^2 / eta^2).

Locality: with the exponent a_i = sum_d (z_d - c_i,d)^2 / eta^2, a node with
a_i > a_max = ln(1 / cutoff) has s_i < cutoff. `active` enumerates only the
nodes with a_i <= a_max, dimension by dimension with the partial sum as the
bound (the factorisation over dimensions), in O(number of active nodes), as
runs of consecutive node indices (`runs`: the identifier's kernel works on
these directly).
Dropping the rest changes W^T S(z) by at most max|w| times the dropped mass
sum_{a_i > a_max} s_i, which `dropped_mass` computes exactly for a given z. On
the paper's lattice (6-D, eta = spacing) the default cutoff 1e-4 keeps about
4000 nodes and drops less than 0.6 % of the total mass sum_i s_i (1e-5: 7500
nodes, < 0.1 %; test/test_rbf_lattice.py checks both against the dense
formula). Why 1e-4: a step costs time in proportion to the active nodes, and
1e-4 is the smallest cutoff at which the identifier reaches 10 000 steps/s on
the 2-core target machine (BENCHMARKS.md); the network with the truncated
Gaussians is itself a localised RBF network, trained and evaluated with the
same truncation, so the cutoff changes the basis slightly, not the method.

Inputs x are mapped onto the lattice by z = (x - center) / scale (the
training range onto [-1, 1]); points outside still evaluate (the Gaussians
just fade).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


LO = -1.0          # the first node's coordinate in every dimension: the lattice spans [-1, 1]^dim


@numba.njit(cache=True, nogil=True)
def factors(z, lo, spacing, inv_eta2, a, g):
    """Per-dimension exponents a[d, k] = (z_d - c_k)^2 / eta^2 and factors g[d, k] = exp(-a[d, k]),
    c_k = lo + k spacing; a, g are (dim, n) outputs. s_i = prod_d g[d, k_d(i)]."""
    for d in range(a.shape[0]):
        for k in range(a.shape[1]):
            delta = z[d] - (lo + k * spacing)
            a[d, k] = delta * delta * inv_eta2
            g[d, k] = np.exp(-a[d, k])


@numba.njit(cache=True, nogil=True)
def _interval(a_d, k_near, budget):
    """(k0, k1): the k with a_d[k] <= budget, grown from the nearest node k_near; an interval, since
    a_d is a parabola in k; k0 > k1 if none."""
    if a_d[k_near] > budget:
        return 0, -1
    k0 = k1 = k_near
    while k0 > 0 and a_d[k0 - 1] <= budget:
        k0 -= 1
    while k1 < a_d.shape[0] - 1 and a_d[k1 + 1] <= budget:
        k1 += 1
    return k0, k1


@numba.njit(cache=True, nogil=True)
def runs(z, a, g, lo, spacing, a_max, part, parts, base, first, last, product):
    """The nodes with exponent sum_d a[d, k_d] <= a_max, as runs of consecutive node indices.

    Run q holds the nodes base[q] + j, j = first[q] .. last[q] (the last dimension's
    index; node index row-major over dimensions), with s = product[q] g[dim - 1, j].
    Depth-first over the other dimensions: at each level the admissible indices
    are an interval, from the exponent budget a_max minus the partial sum so far,
    so nothing outside the kept set is visited and no exp is taken per node. Only
    the first dimension's indices k_0 = part (mod parts) are taken (the share of
    one of ``parts`` threads; parts = 1: all). The outputs need room for
    n^(dim - 1) runs; returns the number of runs.
    """
    dim, n = a.shape
    levels = dim - 1
    near = np.empty(dim, np.int64)                  # the node nearest to z in each dimension
    for d in range(dim):
        near[d] = min(max(int(np.rint((z[d] - lo) / spacing)), 0), n - 1)
    k0, k1 = _interval(a[0], near[0], a_max)
    k0 += (part - k0) % parts
    if levels == 0:
        if k0 > k1 or part > 0:
            return 0
        base[0], first[0], last[0], product[0] = 0, k0, k1, 1.0
        return 1
    k = np.empty(levels, np.int64)
    k_end = np.empty(levels, np.int64)
    partial = np.zeros(levels + 1)                  # exponent sum over the levels fixed so far
    prod = np.ones(levels + 1)                      # and the product of their factors
    offset = np.zeros(levels + 1, np.int64)         # Horner: ((k_0 n + k_1) n + ...) n
    k[0], k_end[0] = k0 - parts, k1
    count, d = 0, 0
    while d >= 0:
        k[d] += parts if d == 0 else 1
        if k[d] > k_end[d]:
            d -= 1
            continue
        kd = k[d]
        partial[d + 1] = partial[d] + a[d, kd]
        prod[d + 1] = prod[d] * g[d, kd]
        offset[d + 1] = (offset[d] + kd) * n
        k0, k1 = _interval(a[d + 1], near[d + 1], a_max - partial[d + 1])
        if d + 1 < levels:
            d += 1
            k[d], k_end[d] = k0 - 1, k1
        elif k0 <= k1:
            base[count], first[count], last[count], product[count] = offset[d + 1], k0, k1, prod[d + 1]
            count += 1
    return count


@numba.njit(cache=True, nogil=True)
def _expand(g_last, base, first, last, product, count, idx_out, s_out):
    """Runs -> (node index, s) pairs; returns the number of nodes."""
    m = 0
    for q in range(count):
        for j in range(first[q], last[q] + 1):
            idx_out[m] = base[q] + j
            s_out[m] = product[q] * g_last[j]
            m += 1
    return m


@numba.njit(cache=True, nogil=True)
def _weighted_sum(z, lo, spacing, inv_eta2, a_max, a, g, base, first, last, product, row_of, W1, W2, f1, f2):
    """f1 += sum_i s_i(z) W1[row_of[i]], f2 += sum_i s_i(z) W2[row_of[i]] over the active nodes i with a row
    (row_of[i] >= 0), walking `runs` directly (no list of nodes is made: 61 us for ~4000 active nodes of the
    demo's model, where `active` and a pass over its list took 129 us). W1 (K, p1), W2 (K, p2) any float rows; f1 (p1,), f2 (p2,) float64."""
    factors(z, lo, spacing, inv_eta2, a, g)
    count = runs(z, a, g, lo, spacing, a_max, 0, 1, base, first, last, product)
    g_last = g[g.shape[0] - 1]
    for q in range(count):
        b, pq = base[q], product[q]
        for j in range(first[q], last[q] + 1):
            row = row_of[b + j]
            if row < 0:
                continue
            sk = pq * g_last[j]
            for t in range(f1.shape[0]):
                f1[t] += sk * W1[row, t]
            for t in range(f2.shape[0]):
                f2[t] += sk * W2[row, t]


@dataclass(frozen=True)
class LatticeSpec:
    """The lattice: ``n_per_dim`` nodes per dimension on [-1, 1]^dim, width ``eta``, cutoff on s_i."""

    dim: int = 6
    n_per_dim: int = 9
    eta: float = 0.25
    cutoff: float = 1e-4

    def __post_init__(self):
        if not (self.dim >= 1 and self.n_per_dim >= 2 and self.eta > 0 and 0 < self.cutoff < 1):
            raise ValueError(f'invalid lattice: {self}')

    @property
    def n_nodes(self) -> int:
        return self.n_per_dim ** self.dim

    @property
    def spacing(self) -> float:
        return 2.0 / (self.n_per_dim - 1)

    def centers(self) -> np.ndarray:
        """(N, dim) node centres, node index = row-major over dimensions (dense use only)."""
        axis = np.linspace(-1.0, 1.0, self.n_per_dim)
        return np.stack(np.meshgrid(*[axis] * self.dim, indexing='ij'), axis=-1).reshape(-1, self.dim)


class RBFLattice:
    """Evaluates S(z) on a `LatticeSpec`: locally (`active`) or, for small lattices, densely (`dense`)."""

    def __init__(self, spec: LatticeSpec = LatticeSpec()):
        self.spec = spec
        self.a_max = float(np.log(1.0 / spec.cutoff))
        self.inv_eta2 = 1.0 / spec.eta ** 2
        self.max_runs = spec.n_per_dim ** (spec.dim - 1)
        self._buffers = self.run_buffers()
        self._idx, self._s = np.empty(0, np.int64), np.empty(0)

    def check_input(self, z: np.ndarray) -> np.ndarray:
        """z (..., dim) as contiguous floats; ValueError unless finite and of the lattice's dimension."""
        z = np.ascontiguousarray(z, float)
        if z.ndim == 0 or z.shape[-1] != self.spec.dim:
            raise ValueError(f'lattice input must be {self.spec.dim} numbers (last axis), got shape {z.shape}')
        if not np.all(np.isfinite(z)):
            shown = z if z.size <= 12 else f'non-finite values in an array of shape {z.shape}'
            raise ValueError(f'lattice input must be {self.spec.dim} finite numbers, got {shown}')
        return z

    def run_buffers(self, parts: int = 1) -> tuple:
        """Work arrays for `factors` and `runs`: a, g (dim, n); base, first, last (parts, max_runs) int,
        product (parts, max_runs): a row for each of ``parts`` threads."""
        dim, n, shape = self.spec.dim, self.spec.n_per_dim, (parts, self.max_runs)
        return (np.empty((dim, n)), np.empty((dim, n)), np.empty(shape, np.int64), np.empty(shape, np.int64),
                np.empty(shape, np.int64), np.empty(shape))

    def active(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(indices, s) of the nodes with s_i >= cutoff at z (dim,), indices increasing; views into
        internal buffers, valid until the next call."""
        z = self.check_input(z)
        if z.ndim != 1:
            raise ValueError(f'active() takes one lattice input ({self.spec.dim},), got shape {z.shape}')
        a, g, *rows = self._buffers
        base, first, last, product = (row[0] for row in rows)
        factors(z, LO, self.spec.spacing, self.inv_eta2, a, g)
        count = runs(z, a, g, LO, self.spec.spacing, self.a_max, 0, 1, base, first, last, product)
        total = int((last[:count] - first[:count] + 1).sum())
        if total > len(self._idx):
            self._idx, self._s = np.empty(total, np.int64), np.empty(total)
        _expand(g[-1], base, first, last, product, count, self._idx, self._s)
        return self._idx[:total], self._s[:total]

    def weighted_sum(self, z: np.ndarray, row_of: np.ndarray, W1: np.ndarray, W2: np.ndarray,
                     f1: np.ndarray, f2: np.ndarray) -> None:
        """f1 += W1^T S(z), f2 += W2^T S(z) over the active nodes at z (dim,), in place: node i's weights
        are the rows W1[row_of[i]] (K, p1), W2[row_of[i]] (K, p2), none where row_of[i] < 0 (a node whose
        weights are zero); f1 (p1,), f2 (p2,) float64. The same sums as over `active`'s list, in its order."""
        z = self.check_input(z)
        if z.ndim != 1:
            raise ValueError(f'weighted_sum() takes one lattice input ({self.spec.dim},), got shape {z.shape}')
        a, g, *rows = self._buffers
        base, first, last, product = (row[0] for row in rows)
        _weighted_sum(z, LO, self.spec.spacing, self.inv_eta2, self.a_max, a, g, base, first, last, product,
                      row_of, W1, W2, f1, f2)

    def dense(self, z: np.ndarray) -> np.ndarray:
        """S(z) (N,) by the definition, every node (small lattices: tests and reference)."""
        diff = self.spec.centers() - np.asarray(z, float)
        return np.exp(-np.einsum('nd,nd->n', diff, diff) / self.spec.eta ** 2)

    def dropped_mass(self, z: np.ndarray) -> float:
        """sum of s_i over the nodes `active` leaves out at z (exact: the sum over all nodes is the
        product of the per-dimension sums of the factors `active` has just computed)."""
        kept = float(self.active(z)[1].sum())
        return float(np.prod(self._buffers[1].sum(axis=1))) - kept
