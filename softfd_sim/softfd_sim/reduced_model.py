"""A hyper-reduced trunk's model: a few displacement modes of the FEM (`softfd_sim.implicit_euler`), its
internal force summed over a few weighted integration cells and ring springs (`softfd_sim.ecsw`).
`softfd_sim.reduced_trunk.ReducedTrunk` steps it.

The positions are x = x_ref + V q, q (r,) the reduced coordinates, V (N, 3, r) modes of displacement
snapshots x_s - x_ref (POD, as the paper reduces the state for identification, eqs. 4-6, but with the
mass as the inner product: the SVD of M^1/2 (X - x_ref), so that V^T M V = I); the clamped base's rows of V
are zero. The reduced internal force and tangent (Galerkin projections of eq. 9) are sampled:

    f_r(q) = sum_{c in C} xi_c V_c^T f_c(x) + sum_{e in S} zeta_e V_e^T f_e(x),
    K_r(q) = sum_{c in C} xi_c B_c^T T_c B_c w_c + sum_{e in S} zeta_e E_e^T K_e E_e,

C the ECSW cells, xi_c >= 0 their weights (`ecsw.sparse_nnls` over the training snapshots), f_c and T_c
the cell's force and clamped tangent (`softfd_sim.materials`), and B_c = dF_c/dq (9, r), constant
(total Lagrangian: F_c = F_c(x_ref) + B_c q); S the sampled ring springs (`softfd_sim.rings`), zeta_e >= 0
their weights (ECSW over the same snapshots, the springs' reduced forces), E_e = d(x_j - x_i)/dq (3, r).
A file without a spring sample (version 1) sums every spring (zeta = 1).

Files (kind ``reduced_model``, docs/file_formats.md): `save` / `load`, with the mesh's node and cell
counts in the metadata, checked against the simulator that loads it.

Units: SI. Node arrays (N, 3); reduced vectors (r,).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from softfd_sim import npz_io
from softfd_sim.ecsw import sparse_nnls
from softfd_sim.elasticity import Elasticity
from softfd_sim.materials import evaluate_elements
from softfd_sim.pod_modes import modes
from softfd_sim.rings import Rings

KIND, VERSION = 'reduced_model', 2
ARRAYS = ('x_ref', 'V', 'cells', 'xi', 'sigma')
SPRING_ARRAYS = ('springs', 'spring_xi')       # version 2: the ring springs' sample (none in version 1)


@dataclass(frozen=True)
class ReducedModel:
    """A fitted reduction (`fit`): the reference shape x_ref (N, 3), m (the rest shape under gravity); the
    mass-orthonormal modes V (N, 3, r), m/sqrt(kg) (V^T M V = I); the sampled cells (C,), indices into the
    `Elasticity`'s cells, and their ECSW weights xi (C,); the singular values of the mass-weighted
    snapshots; ``info``: how it was made (JSON-serialisable; ``tol``, the ECSW tolerance, among it); the
    sampled ring springs (S,), indices into the `Rings`' edges, and their ECSW weights (S,), or None: every
    spring, weight 1."""

    x_ref: np.ndarray
    V: np.ndarray
    cells: np.ndarray
    xi: np.ndarray
    sigma: np.ndarray
    info: dict = field(default_factory=dict)
    springs: np.ndarray | None = None
    spring_xi: np.ndarray | None = None

    def __post_init__(self):
        N = len(self.x_ref)
        if (self.x_ref.shape != (N, 3) or self.V.ndim != 3 or self.V.shape[:2] != (N, 3)
                or self.cells.shape != self.xi.shape or self.cells.ndim != 1
                or not (np.all(np.isfinite(self.x_ref)) and np.all(np.isfinite(self.V)))
                or np.any(self.xi <= 0) or not np.all(np.isfinite(self.xi))):
            raise ValueError('a reduced model needs x_ref (N, 3), V (N, 3, r), cells (C,) and positive weights '
                             f'xi (C,), all finite; got {self.x_ref.shape}, {self.V.shape}, {self.cells.shape}, '
                             f'{self.xi.shape}')
        if (self.springs is None) != (self.spring_xi is None) or (self.springs is not None and (
                self.springs.ndim != 1 or self.springs.shape != self.spring_xi.shape
                or not np.all(np.isfinite(self.spring_xi)) or np.any(self.spring_xi <= 0))):
            raise ValueError('a spring sample needs springs (S,) and positive finite weights spring_xi (S,), or '
                             'neither')

    @property
    def r(self) -> int:
        return self.V.shape[2]

    def check_mesh(self, n_nodes: int, n_cells: int) -> None:
        """ValueError unless the model was made for a mesh of this many nodes and integration cells."""
        if len(self.x_ref) != n_nodes or (len(self.cells) and self.cells.max() >= n_cells) or \
                self.info.get('cells_total', n_cells) != n_cells:
            raise ValueError(f'the reduced model is for a mesh of {len(self.x_ref)} nodes and '
                             f'{self.info.get("cells_total")} cells, the simulator has {n_nodes} and {n_cells}')


def save(path, model: ReducedModel, metadata: dict | None = None) -> str:
    """Write a reduced-model file (``info`` and ``metadata`` in its metadata); returns its content hash."""
    names = ARRAYS + (SPRING_ARRAYS if model.springs is not None else ())
    return npz_io.save(path, KIND, VERSION, {name: getattr(model, name) for name in names},
                       {**model.info, **(metadata or {})})


def load(path) -> ReducedModel:
    """Read a reduced-model file (version 1 or 2); FileFormatError (a ValueError) if it is not a valid one."""
    arrays, metadata, _ = npz_io.load(path, KIND, (1, VERSION), required=ARRAYS)
    try:
        springs = {name: arrays.get(name) for name in SPRING_ARRAYS}
        return ReducedModel(x_ref=arrays['x_ref'].astype(float), V=arrays['V'].astype(float),
                            cells=arrays['cells'].astype(np.int64), xi=arrays['xi'].astype(float),
                            sigma=arrays['sigma'].astype(float), info=metadata,
                            springs=None if springs['springs'] is None else springs['springs'].astype(np.int64),
                            spring_xi=None if springs['spring_xi'] is None else springs['spring_xi'].astype(float))
    except ValueError as exc:
        raise npz_io.FileFormatError(f'{path}: {exc}') from None


def displacement_modes(snapshots: np.ndarray, x_ref: np.ndarray, mass: np.ndarray, fixed: np.ndarray,
                       r: int | None = None, energy: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Mass-orthonormal POD modes of displacement snapshots.

    snapshots : (S, N, 3) positions, m; x_ref (N, 3); mass (N,) lumped masses, kg; fixed (N,) bool.
    Exactly one of ``r`` (mode count) and ``energy`` (fraction of sum sigma^2 to keep, in (0, 1]).
    Returns (V (N, 3, r) with V^T M V = I and zero rows at fixed nodes, sigma (min(S, 3N),)).
    """
    X = np.asarray(snapshots, float) - x_ref
    if X.ndim != 3 or X.shape[1:] != x_ref.shape or not np.all(np.isfinite(X)):
        raise ValueError(f'snapshots must be finite (S, N, 3) = (S, {len(x_ref)}, 3), got {X.shape}')
    X[:, fixed] = 0.0
    root = np.sqrt(np.repeat(mass, 3))
    U, sigma, _ = modes(X.reshape(len(X), -1).T * root[:, None], r, energy)
    return (U / root[:, None]).reshape(len(x_ref), 3, U.shape[1]), sigma


def mass_projector(V: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """V^T M (r, 3N) for modes V (N, 3, r) and lumped masses (N,), kg: q = V^T M (x - x_ref) for V^T M V = I."""
    return (V.reshape(-1, V.shape[2]) * np.repeat(np.asarray(mass, float), 3)[:, None]).T


class SampledCells:
    """The integration cells ``cells`` of an `Elasticity` in the modes V about x_ref, with weights ``xi``: each
    cell's F_ref = F(x_ref) (C, 3, 3) and B = dF/dq (C, 9, r), its weight xi_c w_c (C,), material row and
    fibre direction; `kernel` is the tuple of `softfd_sim.reduced_kernels`. The elasticity's own state
    (rotations, tangents) is left alone."""

    def __init__(self, elasticity: Elasticity, x_ref: np.ndarray, V: np.ndarray, cells: np.ndarray,
                 xi: np.ndarray):
        self.cells = np.asarray(cells, np.int64)
        nodes, grads = elasticity.cells[self.cells], elasticity.grads[self.cells]
        self.params = np.ascontiguousarray(elasticity.params[self.cells])
        self.fibre = np.ascontiguousarray(elasticity.fibre[self.cells])
        self.weight = elasticity.weights[self.cells] * np.asarray(xi, float)          # xi_c w_c
        self.r = V.shape[2]
        self.F_ref = np.einsum('dai,daj->dij', x_ref[nodes], grads)                  # (C, 3, 3)
        self.B = np.ascontiguousarray(np.einsum('dair,daj->dijr', V[nodes], grads).reshape(-1, 9, self.r))

    def kernel(self) -> tuple:
        """(F_ref, B, BwT, weight, params, fibre, quats, R, J) for `softfd_sim.reduced_kernels` (fresh
        rotations)."""
        C = len(self.cells)
        quats = np.zeros((C, 4))
        quats[:, 0] = 1.0
        BwT = np.ascontiguousarray((self.B * self.weight[:, None, None]).reshape(-1, self.r).T)
        return (self.F_ref.reshape(-1).copy(), np.ascontiguousarray(self.B.reshape(-1, self.r)), BwT, self.weight,
                self.params, self.fibre, quats, np.zeros((C, 3, 3)), np.ones(C))

    def cell_forces(self, q: np.ndarray) -> np.ndarray:
        """g_c = xi_c V_c^T f_c at q, (r, C), N: each cell's reduced force (the ECSW columns of `fit`)."""
        F = self.F_ref + (self.B @ q).reshape(len(self.cells), 3, 3)
        _, P, _ = evaluate_elements(self.params, np.ascontiguousarray(F), self.fibre)
        return -(P.reshape(-1, 1, 9) @ self.B)[:, 0].T * self.weight


class SampledSprings:
    """The springs ``springs`` of `Rings` in the modes V about x_ref, with weights ``xi``: their edge vectors
    x_j - x_i = edge_ref + edge_V q (edge_ref (S, 3), edge_V (S, 3, r)), stiffness xi_e k_e and rest
    lengths; `kernel` is the tuple of `softfd_sim.reduced_kernels`."""

    def __init__(self, rings: Rings | None, x_ref: np.ndarray, V: np.ndarray, springs: np.ndarray | None = None,
                 xi: np.ndarray | None = None):
        r = V.shape[2]
        n_edges = 0 if rings is None else len(rings.edges)
        if springs is not None and len(springs) and not 0 <= np.min(springs) <= np.max(springs) < n_edges:
            raise ValueError(f'the reduced model samples ring springs up to index {np.max(springs)}, the simulator '
                             f'has {n_edges} springs')
        if rings is None:
            self.springs = np.zeros(0, np.int64)
            self.edge_ref, self.edge_V = np.zeros((0, 3)), np.zeros((0, 3, r))
            self.stiffness, self.rest_length = np.zeros(0), np.zeros(0)
            return
        self.springs = np.arange(len(rings.edges)) if springs is None else np.asarray(springs, np.int64)
        xi = np.ones(len(self.springs)) if xi is None else np.asarray(xi, float)
        edges = rings.edges[self.springs]
        self.edge_ref = np.ascontiguousarray(x_ref[edges[:, 1]] - x_ref[edges[:, 0]])
        self.edge_V = np.ascontiguousarray(V[edges[:, 1]] - V[edges[:, 0]])                  # (S, 3, r)
        self.stiffness = rings.k[self.springs] * xi
        self.rest_length = rings.rest_length[self.springs]

    def kernel(self) -> tuple:
        """(edge_ref, E, E^T, stiffness, rest_length) for `softfd_sim.reduced_kernels`."""
        E = np.ascontiguousarray(self.edge_V.reshape(-1, self.edge_V.shape[2]))
        return self.edge_ref.reshape(-1).copy(), E, np.ascontiguousarray(E.T), self.stiffness, self.rest_length

    def spring_forces(self, q: np.ndarray) -> np.ndarray:
        """Each spring's reduced force at q, (r, S), N (the ECSW columns of `fit`)."""
        edge = self.edge_ref + self.edge_V @ q
        length = np.linalg.norm(edge, axis=1)
        tension = self.stiffness * np.maximum(length - self.rest_length, 0.0) / length      # t_e / l_e
        return -np.einsum('s,si,sir->rs', tension, edge, self.edge_V)


def _ecsw(columns, Q: np.ndarray, tol: float) -> tuple[np.ndarray, int]:
    """ECSW weights (`ecsw.sparse_nnls`) of the columns ``columns(q)`` (r, D) over reduced snapshots Q (S, r),
    each snapshot's total scaled to unit norm (small forces count as much as large ones); all-zero
    snapshots (every spring slack) are left out. Returns (the weights (D,), the snapshots used)."""
    rows, g = [], None
    for q in Q:
        g = columns(q)
        norm = np.linalg.norm(g.sum(axis=1))
        if norm > 0:
            rows.append(g / norm)
    if not rows:
        return np.zeros(0 if g is None else g.shape[1]), 0
    G = np.concatenate(rows)
    return sparse_nnls(G, G.sum(axis=1), tol), len(rows)


def fit(sim, snapshots: np.ndarray, r: int | None = None, energy: float | None = None, tol: float = 1e-2,
        max_snapshots: int = 200, info: dict | None = None) -> ReducedModel:
    """The reduced model of a `TrunkSimulator` (its mesh, material and rest shape) from position snapshots
    (S, N, 3), m: POD modes (``r`` or ``energy``, `displacement_modes`), then the ECSW cells and ring springs
    at relative tolerance ``tol`` over at most ``max_snapshots`` of them, evenly spaced, projected onto the
    modes (the states the reduced model visits)."""
    el = sim.elasticity
    x_ref = sim.rest_shape
    V, sigma = displacement_modes(snapshots, x_ref, sim.node_mass, sim.mesh.fixed, r, energy)
    pick = np.unique(np.linspace(0, len(snapshots) - 1, min(max_snapshots, len(snapshots))).round().astype(int))
    Q = (mass_projector(V, sim.node_mass) @ (snapshots[pick] - x_ref).reshape(len(pick), -1).T).T
    every = SampledCells(el, x_ref, V, np.arange(len(el.cells)), np.ones(len(el.cells)))
    xi, rows = _ecsw(every.cell_forces, Q, tol)
    cells = np.flatnonzero(xi)
    model = ReducedModel(x_ref=x_ref.copy(), V=V, cells=cells, xi=xi[cells], sigma=sigma,
                         info={**(info or {}), 'r': int(V.shape[2]), 'tol': tol, 'snapshots': len(snapshots),
                               'training_snapshots': rows, 'cells': len(cells), 'cells_total': len(el.cells),
                               'nodes': len(x_ref)})
    return with_spring_sample(model, el.rings, Q, tol) if el.rings is not None else model


def with_spring_sample(model: ReducedModel, rings: Rings, Q: np.ndarray, tol: float = 1e-2) -> ReducedModel:
    """``model`` with its ring springs sampled by ECSW at relative tolerance ``tol`` over reduced snapshots
    Q (S, r) (states the reduced model visits: `fit`'s projected snapshots, or a reduced run's own); a
    model whose snapshots never pull a spring taut keeps no spring."""
    zeta, rows = _ecsw(SampledSprings(rings, model.x_ref, model.V).spring_forces, Q, tol)
    springs = np.flatnonzero(zeta)
    return replace(model, springs=springs, spring_xi=zeta[springs],
                   info={**model.info, 'springs': len(springs), 'springs_total': len(rings.edges),
                         'spring_snapshots': rows, 'spring_tol': tol})
