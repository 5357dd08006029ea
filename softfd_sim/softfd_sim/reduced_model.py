"""A hyper-reduced trunk: the FEM's backward Euler step (`softfd_sim.implicit_euler`) in the span of a few
displacement modes, its internal force summed over a few weighted integration cells (`softfd_sim.ecsw`).

The positions are x = x_ref + V q, q (r,) the reduced coordinates, V (N, 3, r) modes of displacement
snapshots x_s - x_ref (POD, as the paper reduces the state for identification, eqs. 4-6, but with the
mass as the inner product: the SVD of M^1/2 (X - x_ref), so that V^T M V = I); the clamped base's rows of V
are zero. The reduced internal force and tangent (Galerkin projections of eq. 9) are sampled:

    f_r(q) = sum_{c in C} xi_c V_c^T f_c(x),   K_r(q) = sum_{c in C} xi_c B_c^T T_c B_c w_c,

C the ECSW cells, xi_c >= 0 their weights (`ecsw.sparse_nnls` over the training snapshots), f_c and T_c
the cell's force and clamped tangent (`softfd_sim.materials`), and B_c = dF_c/dq (9, r), constant
(total Lagrangian: F_c = F_c(x_ref) + B_c q). The rings (`softfd_sim.rings`: a few hundred springs) are
summed in full. Everything that is not elastic (gravity, the chamber pressures on the walls, a stuck
segment's restraint) is the full model's, evaluated on the reconstructed positions and projected, so
pneumatics, faults and outputs are those of `TrunkSimulator` unchanged. The chamber pressures are taken at
the step's end (``gas``, a `softfd_sim.pneumatics.ChamberGas`): p_i(q_1) = m_i R T / V_i(q_1) - p_atm with
V_i(q) = V_i(q_n) + g_i^T (q - q_n), g_i = V^T dV_i/dx (r,), the air's stiffness sum_i (m_i R T / V_i^2)
g_i g_i^T in the Newton matrix and the gas's energy in the potential. With the pressure of the step's start
(the full solver's, explicit) the converged trunk's buckling walls under vacuum made it alternate from
step to step (+-10 kPa; the tip's second difference 2.7 mm, now 0.08 mm: BENCHMARKS.md session 21).

`ReducedImplicitEuler` is a drop-in for the full `ImplicitEuler` in a `TrunkSimulator` (same ``step``
and ``set_restraint``; `TrunkSimulator.use_reduced_model`): backward Euler, r unknowns, Newton iterations
with a line search on the incremental potential (the full solver's), each solve a dense r x r system.
If the full trajectory lies in the span of V and every cell is kept (xi = 1), the reduced step is the
full step (test_reduced_model.py): what the reduction loses is the part of the motion outside the modes
and the sampling's error, both measured on inputs the fit did not see (bench/reduced_plant.py).

Files (kind ``reduced_model``, docs/file_formats.md): `save` / `load`, with the mesh's node and cell
counts in the metadata, checked against the simulator that loads it.

Units: SI. Node arrays (N, 3); reduced vectors (r,).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softfd_sim import npz_io
from softfd_sim.ecsw import sparse_nnls
from softfd_sim.elasticity import Elasticity
from softfd_sim.implicit_euler import SolverStats
from softfd_sim.materials import evaluate_elements, tangents
from softfd_sim.pneumatics import ChamberGas
from softfd_sim.pod_modes import modes

KIND, VERSION = 'reduced_model', 1
ARRAYS = ('x_ref', 'V', 'cells', 'xi', 'sigma')


@dataclass(frozen=True)
class ReducedModel:
    """A fitted reduction (`fit`): the reference shape x_ref (N, 3), m (the rest shape under gravity); the
    mass-orthonormal modes V (N, 3, r), m/sqrt(kg) (V^T M V = I); the sampled cells (C,), indices into the
    `Elasticity`'s cells, and their ECSW weights xi (C,); the singular values of the mass-weighted
    snapshots; ``info``: how it was made (JSON-serialisable; ``tol``, the ECSW tolerance, among it)."""

    x_ref: np.ndarray
    V: np.ndarray
    cells: np.ndarray
    xi: np.ndarray
    sigma: np.ndarray
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        N = len(self.x_ref)
        if (self.x_ref.shape != (N, 3) or self.V.ndim != 3 or self.V.shape[:2] != (N, 3)
                or self.cells.shape != self.xi.shape or self.cells.ndim != 1
                or not (np.all(np.isfinite(self.x_ref)) and np.all(np.isfinite(self.V)))
                or np.any(self.xi <= 0) or not np.all(np.isfinite(self.xi))):
            raise ValueError('a reduced model needs x_ref (N, 3), V (N, 3, r), cells (C,) and positive weights '
                             f'xi (C,), all finite; got {self.x_ref.shape}, {self.V.shape}, {self.cells.shape}, '
                             f'{self.xi.shape}')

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
    return npz_io.save(path, KIND, VERSION, {name: getattr(model, name) for name in ARRAYS},
                       {**model.info, **(metadata or {})})


def load(path) -> ReducedModel:
    """Read a reduced-model file; FileFormatError (a ValueError) if it is not a valid one."""
    arrays, metadata, _ = npz_io.load(path, KIND, (VERSION,), required=ARRAYS)
    try:
        return ReducedModel(x_ref=arrays['x_ref'].astype(float), V=arrays['V'].astype(float),
                            cells=arrays['cells'].astype(np.int64), xi=arrays['xi'].astype(float),
                            sigma=arrays['sigma'].astype(float), info=metadata)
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


class SampledElasticity:
    """The reduced internal force, energy and tangent of an `Elasticity` at x = x_ref + V q, over the cells
    ``cells`` with weights ``xi`` (the ECSW sample; every cell with xi = 1: the exact Galerkin projection),
    and its rings in full. The elasticity's own state (rotations, tangents) is left alone."""

    def __init__(self, elasticity: Elasticity, x_ref: np.ndarray, V: np.ndarray, cells: np.ndarray,
                 xi: np.ndarray, with_rings: bool = True):
        self.cells = np.asarray(cells, np.int64)
        nodes, grads = elasticity.cells[self.cells], elasticity.grads[self.cells]
        self.params = np.ascontiguousarray(elasticity.params[self.cells])
        self.fibre = np.ascontiguousarray(elasticity.fibre[self.cells])
        self.weight = elasticity.weights[self.cells] * np.asarray(xi, float)          # xi_c w_c
        self.r = V.shape[2]
        self.F_ref = np.einsum('dai,daj->dij', x_ref[nodes], grads)                  # (C, 3, 3)
        self.B = np.ascontiguousarray(np.einsum('dair,daj->dijr', V[nodes], grads).reshape(-1, 9, self.r))
        self._Bw = (self.B * self.weight[:, None, None]).reshape(-1, self.r)         # (9 C, r), weighted
        self.rings = elasticity.rings if with_rings else None
        if self.rings is not None:                   # edge vectors x_j - x_i = edge_ref + edge_V q
            self._edge_ref = self.rings.edge_vectors(x_ref)
            self._edge_V = np.ascontiguousarray(self.rings.edge_vectors(V))               # (K, 3, r)

    def cell_forces(self, q: np.ndarray) -> np.ndarray:
        """g_c = xi_c V_c^T f_c at q, (r, C), N: each sampled cell's reduced force (the rings apart)."""
        F = self.F_ref + (self.B @ q).reshape(len(self.cells), 3, 3)
        _, P, _ = evaluate_elements(self.params, np.ascontiguousarray(F), self.fibre)
        return -(P.reshape(-1, 1, 9) @ self.B)[:, 0].T * self.weight

    def evaluate(self, q: np.ndarray, tangent: bool = True) -> tuple[np.ndarray, np.ndarray | None, float]:
        """(f_r (r,) N, K_r (r, r) N/m or None, energy J) at q (r,)."""
        C, r = len(self.cells), self.r
        F = self.F_ref + (self.B @ q).reshape(C, 3, 3)
        W, P, state = evaluate_elements(self.params, np.ascontiguousarray(F), self.fibre)
        f = -(P.reshape(1, -1) @ self._Bw)[0]
        energy = float(self.weight @ W)
        K = None
        if tangent:
            T = tangents(state, self.fibre).reshape(C, 9, 9)                          # dP_ij / dF_kl
            K = self._Bw.T @ (T @ self.B).reshape(-1, r)
        if self.rings is not None:
            tension, blocks, ring_energy = self.rings.edge_forces(self._edge_ref + self._edge_V @ q)
            f -= self._edge_V.reshape(-1, r).T @ tension.reshape(-1)
            energy += ring_energy
            if tangent:
                K += self._edge_V.reshape(-1, r).T @ (blocks @ self._edge_V).reshape(-1, r)
        return f, None if K is None else 0.5 * (K + K.T), energy


def fit(sim, snapshots: np.ndarray, r: int | None = None, energy: float | None = None, tol: float = 1e-2,
        max_snapshots: int = 200, info: dict | None = None) -> ReducedModel:
    """The reduced model of a `TrunkSimulator` (its mesh, material and rest shape) from position snapshots
    (S, N, 3), m: POD modes (``r`` or ``energy``, `displacement_modes`), then the ECSW cells at relative
    tolerance ``tol`` over at most ``max_snapshots`` of them, evenly spaced, projected onto the modes (the
    states the reduced model visits), each snapshot's reduced force scaled to unit norm (small forces
    count as much as large ones). The rings are not sampled (`SampledElasticity`)."""
    el = sim.elasticity
    x_ref = sim.rest_shape
    V, sigma = displacement_modes(snapshots, x_ref, sim.node_mass, sim.mesh.fixed, r, energy)
    pick = np.unique(np.linspace(0, len(snapshots) - 1, min(max_snapshots, len(snapshots))).round().astype(int))
    every = SampledElasticity(el, x_ref, V, np.arange(len(el.cells)), np.ones(len(el.cells)), with_rings=False)
    VM = mass_projector(V, sim.node_mass)
    rows = []
    for s in pick:
        g = every.cell_forces(VM @ (snapshots[s] - x_ref).reshape(-1))             # (r, D) at x_s projected
        norm = np.linalg.norm(g.sum(axis=1))
        if norm > 0:
            rows.append(g / norm)
    G = np.concatenate(rows)
    xi = sparse_nnls(G, G.sum(axis=1), tol)
    cells = np.flatnonzero(xi)
    return ReducedModel(x_ref=x_ref.copy(), V=V, cells=cells, xi=xi[cells], sigma=sigma,
                        info={**(info or {}), 'r': int(V.shape[2]), 'tol': tol, 'snapshots': len(snapshots),
                              'training_snapshots': len(rows), 'cells': len(cells), 'cells_total': len(el.cells),
                              'nodes': len(x_ref)})


class ReducedImplicitEuler:
    """Backward Euler in the reduced coordinates (module docstring): the `ImplicitEuler` interface
    (``step(x, v, external)``, ``set_restraint``, ``stats``) for a `TrunkSimulator`.

    Parameters
    ----------
    model : a `ReducedModel`; elasticity : the simulator's `Elasticity`; mass : (N,) kg.
    dt : s; rayleigh_mass alpha (1/s), rayleigh_stiffness beta (s): D_r = alpha I + beta K_r(q_n).
    newton_tol : |r| / (h (|f_el| + |f_ext|)) below which a step is accepted; max_newton : iterations.

    Attributes
    ----------
    implicit_pressure : True: `TrunkSimulator.step` gives `step` the chambers' air as ``gas`` (the pressure
        taken at the step's end) and ``external`` without the pressure forces; False on an instance: the
        pressure of the step's start, as the full solver (for comparisons).
    """

    implicit_pressure = True

    def __init__(self, model: ReducedModel, elasticity: Elasticity, mass: np.ndarray, dt: float,
                 rayleigh_mass: float = 0.0, rayleigh_stiffness: float = 0.0, newton_tol: float = 1e-2,
                 max_newton: int = 20):
        if not (dt > 0 and newton_tol > 0 and max_newton >= 1):
            raise ValueError(f'need dt > 0, newton_tol > 0, max_newton >= 1, got {dt}, {newton_tol}, {max_newton}')
        model.check_mesh(len(mass), len(elasticity.cells))
        self.model, self.h = model, float(dt)
        self.alpha, self.beta = float(rayleigh_mass), float(rayleigh_stiffness)
        self.newton_tol, self.max_newton = float(newton_tol), int(max_newton)
        self.x_ref = model.x_ref
        self.sampled = SampledElasticity(elasticity, model.x_ref, model.V, model.cells, model.xi)
        self._V = model.V.reshape(-1, model.r)                                        # (3N, r)
        self._VM = mass_projector(model.V, mass)
        self.k_restraint = np.zeros(len(self._V))
        self.K_s = np.zeros((model.r, model.r))
        self.stats = SolverStats()
        self._face_modes = None     # (the chambers' surfaces, their face modes W): their volume gradients in q
        self._cache = None          # the last step's end: (x, v) returned, (q, w), (f_r, K_r, energy) there

    def set_restraint(self, k_restraint: np.ndarray) -> None:
        """The diagonal restraint stiffness K_s (3N,), N/m, projected: V^T K_s V."""
        k = np.asarray(k_restraint, float)
        if k.shape != self.k_restraint.shape or np.any(k < 0):
            raise ValueError('restraint stiffness must be a non-negative (3N,) array')
        self.k_restraint = k.copy()
        self.K_s = self._V.T @ (k[:, None] * self._V)

    def project(self, x: np.ndarray) -> np.ndarray:
        """q = V^T M (x - x_ref), (r,), of positions x (N, 3)."""
        return self._VM @ (x - self.x_ref).reshape(-1)

    def project_vector(self, v: np.ndarray) -> np.ndarray:
        """V^T M v, (r,), of a node vector v (N, 3) (a velocity)."""
        return self._VM @ v.reshape(-1)

    def positions(self, q: np.ndarray) -> np.ndarray:
        """x = x_ref + V q, (N, 3), m."""
        return self.x_ref + (self._V @ q).reshape(-1, 3)

    def step(self, x: np.ndarray, v: np.ndarray, external, gas: ChamberGas | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Advance (x, v) (N, 3) by one step (``external`` as for `ImplicitEuler.step`: affine in x; with
        ``gas``, the chambers' air, without the pressure forces, which are then taken at the step's end).
        x and v are taken by their projections; returns the new positions and velocities (N, 3)."""
        h, stats, r = self.h, self.stats, self.model.r
        cache = self._cache
        if cache is not None and np.array_equal(cache[0][0], x) and np.array_equal(cache[0][1], v):
            (x0, _), (q0, w0), (f0, K0, e0) = cache     # the state this solver left: its coordinates exactly
        else:                                            # (projected again they differ in the last bits)
            q0, w0 = self.project(x), self.project_vector(v)
            x0 = self.positions(q0)
            f0, K0, e0 = self.sampled.evaluate(q0)
        fe = self._V.T @ external(x0).reshape(-1)                   # V^T f_ext(x_n); its restraint part is
        D = self.alpha * np.eye(r) + self.beta * K0                 # affine: - K_s V (q_1 - q_n)
        if gas is None:
            g, volume, mRT, p_atm = np.zeros((r, 0)), np.ones(0), np.zeros(0), 0.0
        else:
            if self._face_modes is None or self._face_modes[0] is not gas.surfaces:
                self._face_modes = (gas.surfaces, gas.surfaces.face_modes(self.model.V))
            g = gas.surfaces.modal_volume_gradients(gas.area, self._face_modes[1]).T   # (r, C): V^T dV_i/dx
            volume, mRT, p_atm = gas.volume, gas.mRT, gas.p_atm

        def volumes(w1):                                             # V_i at q_n + h w1, linearised
            return volume + h * (w1 @ g)

        def pressure_force(w1):                                      # sum_i p_i(q_1) g_i
            return g @ (mRT / volumes(w1) - p_atm)

        scale = h * (np.linalg.norm(f0) + np.linalg.norm(fe + pressure_force(np.zeros(r)))) or 1.0

        def residual(w1, f1):
            return h * (f1 + fe + pressure_force(w1) - h * self.K_s @ w1) - h * D @ w1 - (w1 - w0)

        def potential(w1, e1):                                       # its gradient is -residual
            V1 = volumes(w1)
            return (0.5 * (w1 - w0) @ (w1 - w0) + 0.5 * h * w1 @ D @ w1 + e1 - h * fe @ w1
                    + 0.5 * h * h * w1 @ self.K_s @ w1 + np.sum(p_atm * V1 - mRT * np.log(V1)))

        # the first iterate keeps the velocity (then Newton from there, with the tangent where it is)
        w1, f1, K1, e1 = w0, f0, K0, e0
        if np.any(w0):
            f1, K1, e1 = self.sampled.evaluate(q0 + h * w0)
        res = residual(w1, f1)
        stats.newton = 0
        while np.linalg.norm(res) > self.newton_tol * scale and stats.newton < self.max_newton:
            stats.newton += 1
            K_air = (g * (mRT / volumes(w1) ** 2)) @ g.T             # the air's stiffness, sum_i k_i g_i g_i^T
            delta = np.linalg.solve(np.eye(r) + h * D + h * h * (K1 + self.K_s + K_air), res)
            phi0, slope, step = potential(w1, e1), res @ delta, 1.0
            for _ in range(10):
                wt = w1 + step * delta
                ft, Kt, et = self.sampled.evaluate(q0 + h * wt)
                if potential(wt, et) <= phi0 - 1e-4 * step * slope:
                    break
                step *= 0.5
                stats.backtracks += 1
            w1, f1, K1, e1 = wt, ft, Kt, et
            res = residual(w1, f1)
        norm = np.linalg.norm(res)
        stats.newton_residual = norm / scale
        stats.total_newton += stats.newton
        stats.steps += 1
        if norm > self.newton_tol * scale:
            stats.newton_not_converged += 1
        q1 = q0 + h * w1
        x1, v1 = self.positions(q1), (self._V @ w1).reshape(-1, 3)
        self._cache = ((x1, v1), (q1, w1), (f1, K1, e1))
        return x1.copy(), v1.copy()
