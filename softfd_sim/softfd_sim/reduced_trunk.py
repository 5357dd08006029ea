"""The trunk stepped by its hyper-reduced model (`softfd_sim.reduced_model`) in the reduced coordinates alone:
a step whose cost does not depend on the mesh.

The state is q, w (r,): positions x = x_ref + V q, velocities V w (the full arrays only on demand, `x`, `v`).
Every term of the reduced equations is a precomputed reduced quantity or a sampled entity:

- the internal force and its clamped tangent: the sampled cells and ring springs (`reduced_kernels`);
- gravity V^T f_g (r,); a stuck segment's restraint V^T K_s V (r, r) and its anchor's force, made when a
  fault starts or ends;
- the chamber volumes: a closed surface's volume is a cubic polynomial in its nodes' positions, so in the
  modes it is exactly V_i(q) = c_i + a_i . q + q^T Q_i q + T_i[q, q, q] (`ModalVolumes`), its gradient
  g_i = V^T dV_i/dx (the modal pressure load per pascal) as exact;
- the end effector (the cap top's centroid) and the cap's pose: linear in q (the pose's cross-covariance
  too, then one 3 x 3 SVD: `softfd_sim.rigid.kabsch_from_covariance`).

The step (backward Euler, the full FEM's eq. 9 in the span of V, as `softfd_sim.implicit_euler`): the
velocity w_1 with q_1 = q_n + h w_1 and

    r(w_1) = h (f_r(q_1) + f_g + f_s(q_n) - h K_s w_1 + sum_i p_i(q_1) g_i) - h D w_1 - (w_1 - w_n) = 0,

the chambers' pressure at the step's end, p_i = m_i R T / (V_i(q_n) + h g_i . w_1) - p_atm (the volume
linearised over the step), Rayleigh damping D = alpha I + beta K_t. Newton's method with a line search on
the incremental potential (its gradient is -r), on the matrix I + h D + h^2 (K_t + K_s + K_air(w_1)),
symmetric positive definite (solved by Cholesky): a quasi-Newton method. K_t is the clamped reduced
tangent, assembled at most ``tangent_every`` (10) steps earlier (and again at once after a step that needed
more than two iterations, and when a restraint changes), since assembling it costs about fifteen force
evaluations; between two assemblies each step's secant (its dq and the internal force's change) updates it
by BFGS (``secant``), so K_t keeps the stiffness along the directions the trunk has just moved in (inflation
stiffens it fastest) and stays symmetric positive definite; a step that does not converge on an updated
tangent is taken again on a new one. Convergence criterion: |r| <= ``newton_tol`` h (|f_r(q_n)| + |f_g +
f_s + sum_i p_i(q_n) g_i|), the full solver's, at most ``max_newton`` iterations. ``tangent_every`` = 1 is
the equations of the full FEM (K_t at each step's start) in the span of V: with every cell kept and the
motion in the span, the full step exactly (test_reduced_model.py). The damping's tangent, updated rather
than assembled at each step, is the one approximation the mesh-free step adds. Why 10 with the secant
(bench/reduced_trunk.py, BENCHMARKS.md "The reduced trunk", side by side in one run): 1.22x the speed of a
tangent at most 3 steps old without updates (0.16 tangents a step against 0.36) and 3.6x the lag-free step
(a tangent every step); the tip against the full FEM on the held-out inputs within 0.2 mm of the 3-step
lag's (6.34 / 2.97 mm max / rms on the demo's input against 6.20 / 2.80) and, against the lag-free step's
own tip (the exact reduced equations), 0.54 mm at most where the 3-step lag drifts 1.07 mm (the demo's
input, 8 s); 25 or 50 steps need more iterations and halvings and are no faster. Refreshing the tangent
where its secant mispredicts the force's change was tried: the clamped tangent mispredicts it by more than
half on most steps (the clamping), so that refreshes nearly every step. Over the first 0.12 s from rest
the lag adds 4.3 % of the motion to the reduction's 5.4 % (test_plant_runs.py; the 3-step lag: 3 %).

Units: SI. Reduced vectors (r,) in m sqrt(kg) (V^T M V = I).
"""

from __future__ import annotations

import math

import numpy as np

from softfd_sim.implicit_euler import SolverStats
from softfd_sim.pneumatics import R_AIR, ChamberSurfaces, PneumaticParams, gauge_pressure
from softfd_sim.reduced_kernels import (modal_volumes, new_tangent_state, newton_step, sampled_forces,
                                       sampled_tangent, secant_update)
from softfd_sim.reduced_model import ReducedModel, SampledCells, SampledSprings, mass_projector
from softfd_sim.rigid import kabsch_from_covariance
from softfd_sim.trunk import DEFAULT_MARKERS, MaterialParams, SimulationError, TrunkSimulator


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """u x v over the axis 1 of both (the coordinates), broadcast over the others."""
    return np.cross(u, v, axis=1)


class ModalVolumes:
    """The chambers' volumes as exact cubic polynomials in the modal coordinates q (module docstring).

    With a face's nodes at a = a_0 + A q, b = b_0 + B q, c = c_0 + C q (A, B, C (3, r): the modes there), the
    divergence theorem (normals into the chamber, `ChamberSurfaces.volumes`) gives V = -1/6 sum_f det[a, b, c],
    whose expansion in q has terms of degree 0 to 3. Kept: the constant c0 (n_c,), the linear a1 (n_c, r),
    the symmetric quadratic Q2 (n_c, r, r) (the gradient's linear part) and the cubic's gradient G3
    (n_c, r, r^2), so that grad V = a1 + Q2 q + G3 (q (x) q) and, each part homogeneous,
    V = c0 + q . (a1 + 1/2 Q2 q + 1/3 G3 (q (x) q)).
    """

    def __init__(self, surfaces: ChamberSurfaces, x_ref: np.ndarray, V: np.ndarray):
        r = V.shape[2]
        self.n = surfaces.n_chambers
        self.c0, self.a1 = np.zeros(self.n), np.zeros((self.n, r))
        self.Q2, G3 = np.zeros((self.n, r, r)), np.zeros((self.n, r, r, r))
        for i in range(self.n):
            faces = surfaces.faces[surfaces.owner == i]
            a0, b0, c0 = (x_ref[faces[:, k]] for k in range(3))           # (F, 3)
            A, B, C = (V[faces[:, k]] for k in range(3))                  # (F, 3, r)
            bc0 = _cross(b0, c0)
            Bc0, b0C = _cross(B, c0[:, :, None]), _cross(b0[:, :, None], C)               # (F, 3, r)
            BC = _cross(B[:, :, :, None], C[:, :, None, :])                              # (F, 3, r, r)
            self.c0[i] = -np.einsum('fi,fi->', a0, bc0) / 6.0
            self.a1[i] = -(np.einsum('fik,fi->k', A, bc0) + np.einsum('fi,fik->k', a0, Bc0 + b0C)) / 6.0
            Q = -(np.einsum('fik,fil->kl', A, Bc0 + b0C) + np.einsum('fi,fikl->kl', a0, BC)) / 6.0
            self.Q2[i] = Q + Q.T
            T = -(A.transpose(2, 0, 1).reshape(r, -1) @ BC.reshape(-1, r * r)).reshape(r, r, r) / 6.0
            G3[i] = T + T.transpose(1, 0, 2) + T.transpose(2, 0, 1)                      # d/dq_k of T[q, q, q]
        self.G3 = G3.reshape(self.n, r, r * r)
        self.kernel = (self.c0, self.a1, np.ascontiguousarray(self.Q2), np.ascontiguousarray(self.G3))

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(volumes (n_c,), m^3, gradients g (n_c, r), m^2 per modal unit) at q (r,)."""
        V, g = np.empty(self.n), np.empty((self.n, len(q)))
        modal_volumes(q, self.kernel, V, g)
        return V, g


class ReducedSolver:
    """Backward Euler in the reduced coordinates with a lagged tangent (module docstring): `step`.

    Parameters
    ----------
    model : a `ReducedModel`; elasticity : the simulator's `Elasticity` (its cells, rings and materials);
    dt : s; rayleigh_mass alpha (1/s), rayleigh_stiffness beta (s).
    newton_tol, max_newton : the convergence criterion (module docstring).
    tangent_every : steps at most between two tangents K_t (1: every step, the lag-free equations).

    Attributes
    ----------
    implicit_pressure : True: the chambers' pressure at the step's end (module docstring); False on an
        instance: at its start (explicit), for comparisons.
    secant : True: the tangent is updated by BFGS between two assemblies (module docstring); False on an
        instance: kept as assembled, for comparisons.
    stats : `SolverStats` (``newton``: the last step's iterations; ``factorizations``: the tangents made).
    inverted : sampled cells with det F <= 0 at the last evaluation.
    """

    implicit_pressure = True
    secant = True

    def __init__(self, model: ReducedModel, elasticity, dt: float, rayleigh_mass: float = 0.0,
                 rayleigh_stiffness: float = 0.0, newton_tol: float = 1e-2, max_newton: int = 20,
                 tangent_every: int = 10):
        if not (dt > 0 and newton_tol > 0 and max_newton >= 1 and tangent_every >= 1):
            raise ValueError(f'need dt > 0, newton_tol > 0, max_newton >= 1, tangent_every >= 1, got {dt}, '
                             f'{newton_tol}, {max_newton}, {tangent_every}')
        self.model, self.h, self.r = model, float(dt), model.r
        self.alpha, self.beta = float(rayleigh_mass), float(rayleigh_stiffness)
        self.newton_tol, self.max_newton, self.tangent_every = float(newton_tol), int(max_newton), int(tangent_every)
        self._sampled = SampledCells(elasticity, model.x_ref, model.V, model.cells, model.xi)
        self.springs = SampledSprings(elasticity.rings, model.x_ref, model.V, model.springs, model.spring_xi).kernel()
        self.K_s = np.zeros((self.r, self.r))
        self.K_t = np.zeros((self.r, self.r))
        self.stats = SolverStats()
        self.restart()

    def restart(self) -> None:
        """Forget the last step (its force, its tangent, the cells' warm starts): the next step is a first."""
        self._age = None                          # steps since K_t was made (None: never)
        self._start = None                        # (q, f_r(q), energy) at the last step's end
        self._tangent_state = new_tangent_state(len(self.model.cells))
        self.cells = self._sampled.kernel()       # fresh rotations

    def set_restraint(self, K_s: np.ndarray) -> None:
        """The restraint stiffness in the modes, V^T K_s V (r, r), N/m; the next step makes a new tangent."""
        self.K_s = np.array(K_s, float)
        self._age = None

    def forces(self, q: np.ndarray) -> tuple[np.ndarray, float]:
        """(f_r (r,), N, elastic energy, J) at q (r,)."""
        f = np.empty(self.r)
        return f, sampled_forces(q, self.cells, self.springs, f)

    def tangent(self, q: np.ndarray) -> np.ndarray:
        """The clamped reduced tangent (r, r), N/m, at q (r,)."""
        K = np.empty((self.r, self.r))
        sampled_tangent(q, self.cells, self.springs, self._tangent_state, K)
        return K

    @property
    def inverted(self) -> int:
        return int(np.sum(self.cells[8] <= 0.0))

    def step(self, q0: np.ndarray, w0: np.ndarray, fe: np.ndarray, volume: np.ndarray, g: np.ndarray,
             mRT: np.ndarray, p_atm: float) -> tuple[np.ndarray, np.ndarray]:
        """(q_1, w_1) from (q0, w0) (r,): fe (r,) gravity and the restraint's force at q0, N; the chambers'
        volumes (n_c,), m^3, their gradients g (n_c, r) and air m R T (n_c,), J, at q0; p_atm, Pa."""
        stats = self.stats
        if self._start is not None and np.array_equal(self._start[0], q0):
            f0, e0 = self._start[1], self._start[2]          # the state this solver left
        else:
            f0, e0 = self.forces(q0)
        w1, f1 = np.empty(self.r), np.empty(self.r)
        while True:
            if self._age is None or self._age >= self.tangent_every:
                self.K_t = self.tangent(q0)
                self._age = 0
                stats.factorizations += 1
            e1, stats.newton, halvings, stats.newton_residual = newton_step(
                q0, w0, f0, e0, self.h, self.alpha, self.beta, self.K_t, self.K_s, fe, g, volume, mRT, p_atm,
                self.implicit_pressure, self.newton_tol, self.max_newton, self.cells, self.springs, w1, f1)
            stats.backtracks += halvings
            stats.total_newton += stats.newton
            if stats.newton_residual <= self.newton_tol or self._age == 0:
                break
            self._age = None                                  # not converged on an old tangent: again on a new one
            stats.refreshes += 1
        self._age += 1
        if stats.newton > 2:                                  # the lagged tangent slows Newton down
            self._age = self.tangent_every
        stats.steps += 1
        if stats.newton_residual > self.newton_tol:
            stats.newton_not_converged += 1
        q1 = q0 + self.h * w1
        if self.secant and self._age < self.tangent_every:
            secant_update(self.K_t, q1 - q0, f0 - f1)
        self._start = (q1, f1, e1)
        return q1, w1


class ReducedTrunk(TrunkSimulator):
    """A `TrunkSimulator` stepped by its hyper-reduced model in the reduced coordinates (module docstring):
    the same parameters, faults, pneumatics and outputs; ``x`` and ``v`` are reconstructed on demand.

    Parameters
    ----------
    mesh, material, pneumatics, dt, markers : as `TrunkSimulator`.
    model : a `ReducedModel` fitted on this mesh and plant; its reference shape is checked to be in balance
        under gravity here (one force evaluation, instead of solving for the rest shape and factorising the
        full solver: 20 s on the quadratic mesh); ValueError if it is not (a model of another plant,
        material or gravity) or is for another mesh.
    newton_tol, max_newton, tangent_every : `ReducedSolver`'s.
    """

    def __init__(self, mesh, material: MaterialParams = MaterialParams(), pneumatics: PneumaticParams = PneumaticParams(),
                 dt: float = 0.01, model: ReducedModel | None = None, markers: np.ndarray = DEFAULT_MARKERS,
                 newton_tol: float = 1e-2, max_newton: int = 20, tangent_every: int = 10):
        if model is None:
            raise ValueError('a ReducedTrunk needs its reduced model')
        self.model = model
        self._solver_options = dict(newton_tol=newton_tol, max_newton=max_newton, tangent_every=tangent_every)
        super().__init__(mesh, material, pneumatics, dt, markers)

    def _make_solver(self, solver_tol: float) -> None:
        model, m = self.model, self.material
        model.check_mesh(self.mesh.n_nodes, len(self.elasticity.cells))
        self._settled = self._balanced_reference(model)
        self.solver = ReducedSolver(model, self.elasticity, self.dt, m.rayleigh_mass, m.rayleigh_stiffness,
                                    **self._solver_options)
        V = model.V
        self._V = V.reshape(-1, model.r)                                               # (3N, r)
        self._VM = mass_projector(V, self.node_mass)
        self._gravity = self._V.T @ self.gravity_force.reshape(-1)
        self._restraint_force = np.zeros(model.r)               # V^T K_s (anchor - x_ref): f_s = that - K_s q
        self.volumes = ModalVolumes(self.chambers, model.x_ref, V)
        top = self.mesh.cap_top
        self._top_ref, self._top_modes = model.x_ref[top].mean(axis=0), V[top].mean(axis=0)    # (3,), (3, r)
        ref = self._cap_ref - self._cap_ref.mean(axis=0)                                       # (K, 3)
        self._cov_ref = ref.T @ (model.x_ref[top] - self._top_ref)                             # (3, 3)
        self._cov_modes = np.einsum('ki,kjr->ijr', ref, V[top] - self._top_modes)              # (3, 3, r)
        self.q, self.w = np.zeros(model.r), np.zeros(model.r)
        self._volumes_at = None                                  # (q, volumes, gradients) at that q

    def _balanced_reference(self, model: ReducedModel) -> np.ndarray:
        """The model's reference shape (N, 3), m, once checked to be this simulator's rest shape: the
        elastic forces there balance gravity on the free nodes to 1e-6 of a node's weight (the fitted
        reference: 1e-8; another plant's: 80x a node's weight)."""
        free = ~self.mesh.fixed
        residual = np.abs(self.elasticity.forces(model.x_ref) + self.gravity_force)[free].max()
        weight = np.abs(self.gravity_force).max()
        if not residual <= 1e-6 * weight:
            raise ValueError(f'the reduced model was fitted on another rest shape (another plant, material or '
                             f'gravity): its reference shape is out of balance here by {residual:.3g} N, a node '
                             f'weighs at most {weight:.3g} N; fit it for this simulator')
        return model.x_ref.copy()

    def reset(self) -> None:
        """Back to rest (`TrunkSimulator.reset`), the solver restarted: a run after a reset is a fresh one's."""
        self.solver.restart()
        super().reset()

    # --- the state in the modes --------------------------------------------------------------------
    @property
    def x(self) -> np.ndarray:
        """Node positions x_ref + V q (N, 3), m (made on demand)."""
        return self.model.x_ref + (self._V @ self.q).reshape(-1, 3)

    @x.setter
    def x(self, value: np.ndarray) -> None:
        self.q = self.project(value)

    @property
    def v(self) -> np.ndarray:
        """Node velocities V w (N, 3), m/s (made on demand)."""
        return (self._V @ self.w).reshape(-1, 3)

    @v.setter
    def v(self, value: np.ndarray) -> None:
        self.w = self._VM @ np.asarray(value, float).reshape(-1)

    def project(self, x: np.ndarray) -> np.ndarray:
        """q = V^T M (x - x_ref), (r,), of positions x (N, 3)."""
        return self._VM @ (np.asarray(x, float) - self.model.x_ref).reshape(-1)

    # --- outputs in closed form ----------------------------------------------------------------------
    def _volumes(self) -> tuple[np.ndarray, np.ndarray]:
        """The chambers' volumes and gradients at the current q (kept for the next step's start)."""
        if self._volumes_at is None or not np.array_equal(self._volumes_at[0], self.q):
            self._volumes_at = (self.q.copy(), *self.volumes(self.q))
        return self._volumes_at[1], self._volumes_at[2]

    def chamber_volume(self) -> np.ndarray:
        return self._volumes()[0].copy()

    def end_effector(self) -> np.ndarray:
        return np.concatenate([self._top_ref + self._top_modes @ self.q, self._top_modes @ self.w])

    def cap_pose(self) -> tuple[np.ndarray, np.ndarray]:
        R, t = kabsch_from_covariance(self._cov_ref + self._cov_modes @ self.q, self._cap_ref.mean(axis=0),
                                      self._top_ref + self._top_modes @ self.q)
        return R, R @ self._cap_origin + t

    # --- faults and stepping -------------------------------------------------------------------------
    def _apply_restraint(self) -> None:
        k = self._k_restraint.reshape(-1)
        held = np.nan_to_num(self._anchor.reshape(-1) - self.model.x_ref.reshape(-1))   # 0 where not held
        self.solver.set_restraint(self._V.T @ (k[:, None] * self._V))
        self._restraint_force = self._V.T @ (k * held)

    def step(self, u) -> None:
        """Advance one step of dt with the command u (3,) in [-1, 1] (clipped; non-finite rejected)."""
        self._command(u)
        volume, g = self._volumes()
        gauge = gauge_pressure(self.air_mass, volume, self.pneumatics)
        fe = self._gravity + self._restraint_force - self.solver.K_s @ self.q
        q, w = self.solver.step(self.q, self.w, fe, volume, g, self.air_mass * R_AIR * self.pneumatics.temperature,
                                self.pneumatics.p_atm)
        if not math.isfinite(np.dot(q, q) + np.dot(w, w)):     # finite iff every entry is (an overflow fails too)
            raise SimulationError(f'non-finite state at t = {self.time:.3f} s')
        self.q, self.w = q, w
        self._advance_air(gauge)
