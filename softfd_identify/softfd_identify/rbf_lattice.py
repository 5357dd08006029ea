"""Gaussian RBF network on a regular lattice (paper eq. 7, Section IV-D2), evaluated locally.

Nodes c_i on the regular lattice of ``n_per_dim`` points per dimension over
[-1, 1]^dim (the paper: 9 per dimension in r = 6, N = 9^6 = 531441), all of
width eta (the paper: 0.25):

    s_i(z) = exp(-|z - c_i|^2 / eta^2) = prod_d exp(-(z_d - c_i,d)^2 / eta^2).

Locality: with the exponent a_i = sum_d (z_d - c_i,d)^2 / eta^2, a node with
a_i > a_max = ln(1 / cutoff) has s_i < cutoff. `active` enumerates only the
nodes with a_i <= a_max, dimension by dimension with the partial sum as the
bound (the factorisation over dimensions), in O(number of active nodes).
Dropping the rest changes W^T S(z) by at most max|w| times the dropped mass
sum_{a_i > a_max} s_i, which `dropped_mass` computes exactly for a given z; the
default cutoff 1e-5 keeps it below 2.5e-3 of the total mass sum_i s_i (the
6-D lattice at eta = spacing; test/test_rbf_lattice.py checks it against the
dense formula).

Inputs x are mapped onto the lattice by z = (x - center) / scale (the
training range onto [-1, 1]); points outside still evaluate (the Gaussians
just fade).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def _active(z, n, lo, spacing, inv_eta2, a_max, idx_out, s_out):
    """Enumerate nodes with exponent <= a_max; fills idx_out, s_out; returns their count (-1: overflow).

    Depth-first over dimensions; the exponent's partial sum over the dimensions
    fixed so far bounds the rest (each term is >= 0), and the Gaussian is the
    product of the per-dimension factors, so no exp is taken per node.
    """
    dim = z.shape[0]
    a = np.empty((dim, n))
    g = np.empty((dim, n))
    for d in range(dim):
        for k in range(n):
            delta = z[d] - (lo + k * spacing)
            a[d, k] = delta * delta * inv_eta2
            g[d, k] = np.exp(-a[d, k])
    strides = np.empty(dim, np.int64)
    stride = 1
    for d in range(dim - 1, -1, -1):
        strides[d] = stride
        stride *= n
    k = np.zeros(dim, np.int64)
    k_end = np.zeros(dim, np.int64)     # last candidate index at each level
    partial = np.zeros(dim + 1)        # exponent sum over dimensions < d
    product = np.ones(dim + 1)         # Gaussian factor product over dimensions < d
    offset = np.zeros(dim + 1, np.int64)
    eta = 1.0 / np.sqrt(inv_eta2)
    count = 0
    capacity = idx_out.shape[0]
    d = 0
    # the candidates at a level are the k with (z_d - c_k)^2 / eta^2 <= a_max - partial: an interval
    # around z_d (one index of slack each side against rounding; the exact test below decides)
    reach = eta * np.sqrt(a_max)
    k[0] = max(int(np.floor((z[0] - lo - reach) / spacing)), 0) - 1
    k_end[0] = min(int(np.ceil((z[0] - lo + reach) / spacing)), n - 1)
    while d >= 0:
        k[d] += 1
        if k[d] > k_end[d]:
            d -= 1
            continue
        total = partial[d] + a[d, k[d]]
        if total > a_max:
            continue
        if d == dim - 1:
            if count >= capacity:
                return -1
            idx_out[count] = offset[d] + k[d] * strides[d]
            s_out[count] = product[d] * g[d, k[d]]
            count += 1
        else:
            partial[d + 1] = total
            product[d + 1] = product[d] * g[d, k[d]]
            offset[d + 1] = offset[d] + k[d] * strides[d]
            d += 1
            reach = eta * np.sqrt(a_max - total)
            k[d] = max(int(np.floor((z[d] - lo - reach) / spacing)), 0) - 1
            k_end[d] = min(int(np.ceil((z[d] - lo + reach) / spacing)), n - 1)
    return count


@dataclass(frozen=True)
class LatticeSpec:
    """The lattice: ``n_per_dim`` nodes per dimension on [-1, 1]^dim, width ``eta``, cutoff on s_i."""

    dim: int = 6
    n_per_dim: int = 9
    eta: float = 0.25
    cutoff: float = 1e-5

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
        self._a_max = float(np.log(1.0 / spec.cutoff))
        self._inv_eta2 = 1.0 / spec.eta ** 2
        capacity = min(spec.n_nodes, 1 << 16)
        self._idx = np.empty(capacity, np.int64)
        self._s = np.empty(capacity)

    def active(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(indices, s) of the nodes with s_i >= cutoff at z (dim,); views into internal buffers."""
        z = np.ascontiguousarray(z, float)
        if z.shape != (self.spec.dim,) or not np.all(np.isfinite(z)):
            raise ValueError(f'lattice input must be {self.spec.dim} finite numbers, got {z}')
        while True:
            count = _active(z, self.spec.n_per_dim, -1.0, self.spec.spacing, self._inv_eta2, self._a_max,
                            self._idx, self._s)
            if count >= 0:
                return self._idx[:count], self._s[:count]
            self._idx = np.empty(2 * len(self._idx), np.int64)
            self._s = np.empty(2 * len(self._s))

    def dense(self, z: np.ndarray) -> np.ndarray:
        """S(z) (N,) by the definition, every node (small lattices: tests and reference)."""
        diff = self.spec.centers() - np.asarray(z, float)
        return np.exp(-np.einsum('nd,nd->n', diff, diff) / self.spec.eta ** 2)

    def dropped_mass(self, z: np.ndarray) -> float:
        """sum of s_i over the nodes `active` leaves out at z (exact, via the per-dimension factors)."""
        axis = np.linspace(-1.0, 1.0, self.spec.n_per_dim)
        total = np.prod([np.exp(-(zd - axis) ** 2 / self.spec.eta ** 2).sum() for zd in np.asarray(z, float)])
        return float(total - self.active(z)[1].sum())
