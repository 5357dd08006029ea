"""Backward Euler for M v' = f(q, v) (eq. 9), Newton iterations with a line search where one
linearised step is not accurate enough (SOFA's EulerImplicitSolver is that first step alone).

With Rayleigh damping D = alpha M + beta K_0 (K_0 the tangent stiffness at the step's start;
restraints K_s are undamped springs), backward Euler asks for v_1 (and q_1 = q_n + h v_1) with

    r(v_1) = h (f_el(q_1) + f_ext(q_1) - D v_1) - M (v_1 - v_n) = 0,

f_ext the forces `external` gives (gravity and the chamber pressures, evaluated by the caller at the
step's start, and the restraint springs). The first iteration is the linearised step

    (M + h D + h^2 (K_0 + K_s)) dv = h (f(q_n) - D v_n - h (K_0 + K_s) v_n),   v_1 = v_n + dv;

then r(v_1) is evaluated (its elastic force at q_1 is the next step's start force, and K_0 v_1 is
summed from the products CG made, so this costs no stiffness product) and, while |r| > ``newton_tol``
times the step's force impulse h (|f_el| + |f_ext|) and fewer than ``max_newton`` iterations ran, a Newton step
(M + h alpha M + h beta K_0 + h^2 (K(q_1) + K_s)) delta = r follows (two stiffness products per CG
iteration), with a backtracking (Armijo) line search on the incremental potential

    Phi(v_1) = 1/2 |v_1 - v_n|_M^2 + h/2 (alpha |v_1|_M^2 + beta v_1^T K_0 v_1) + E_el(q_1) - W_ext(q_1),

whose gradient is -r (W_ext: the work of the affine f_ext, exact by the trapezoidal rule). Every
stiffness is the clamped, positive semi-definite tangent of `softfd_sim.materials`, so each system
is symmetric positive definite and delta a descent direction. Backward Euler is unconditionally
stable for the linear part and dissipates energy in the high modes, which is what lets dt = 10 ms run
meshes whose stiffest element modes are far above 1/dt.

The criterion, measured (softfd_sim/README.md, "Time integration"): ``newton_tol`` = 3e-2. On the
prototype plant under the training input the linearised step alone leaves a median residual of ~5e-3 and
moves the tip by at most 0.26 mm from steps solved to 1e-4 over 8 s, while backward Euler's own error (dt
10 ms against 5 ms) is 1.4 mm: Newton at 1e-3 ran 0.8 iterations per step and cost 1.8x for a correction
5x below the scheme's truncation error. At 3e-2 it runs where the linearisation is poor (0.05 iterations
per step there, on fast inflation; a bar released from 40 % stretch, test_large_strain), the tip stays
within 0.23 mm of the converged steps, at 1.04x the cost of the linearised step alone. (The Newton matrix
keeps the exact h beta K_0: with the current tangent in its place, one product per CG iteration fewer,
that released bar still had a residual of 0.18 after 8 iterations.)

The linear systems are solved by preconditioned conjugate gradients, the operator applied
matrix-free. The preconditioner is a sparse LU factor of the same matrix at the element tangents of its
factorisation (at first the rest shape), warped by the per-node rotations since then,
P^-1 r = Q_n A_f^-1 Q_n^T r with Q_n = R_n R_n,f^T, so that it stays close to the current matrix when
the trunk bends. Where the tangent changes with more than rotation the warp is not enough (the
paper-size mesh bent far: CG iterations climb from 1 to ~10 per step within 2 s of the training input;
a hyperelastic plant stretched: ~3 on the default mesh), so when the running mean of the iterations
exceeds ``refresh_iterations`` (1.5) the factor is made again at the current tangents (at most every
``refresh_min_steps`` steps). On the prototype plant, default mesh, training input: threshold 4 gave
2.9 CG iterations per step and 30.3 steps/s, 2 gave 2.2 and 34.1, 1.5 gave 2.0 and 35.6 (1.18x), a
refresh every ~40 steps at ~75 ms each; 1.2 with refreshes every 10 steps at most, 38.8 (BENCHMARKS.md). It is also refactored when the restraint
stiffness changes (a fault). Fixed DOFs (the clamped base) are removed from the system.

Units: SI; vectors are flattened (N, 3) node arrays, DOF order (node, axis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


@dataclass
class SolverStats:
    """Counters of the last step and totals (for diagnostics and benchmarks)."""

    iterations: int = 0
    residual: float = 0.0
    total_iterations: int = 0
    steps: int = 0
    factorizations: int = 0
    refreshes: int = 0            # factorisations at the current rotations (the iterations had climbed)
    not_converged: int = 0        # CG solves that stopped at max_iter
    newton: int = 0               # Newton iterations of the last step after the linearised one
    total_newton: int = 0
    backtracks: int = 0           # line-search halvings, in all
    newton_residual: float = 0.0  # |r| / (h (|f_el| + |f_ext|)) at the end of the last step
    newton_not_converged: int = 0  # steps that ended at max_newton above newton_tol


class ImplicitEuler:
    """One linearised backward Euler step at a time.

    Parameters
    ----------
    mass : (N,) lumped nodal masses, kg.
    elasticity : object with ``forces(x)``, ``stiffness_product(dx, state)``,
        ``stiffness_matrix(state)``, ``tangent_state()`` and ``node_rotations()`` (an `Elasticity`).
    fixed : (N,) bool, nodes held in place.
    dt : time step h, s.
    rayleigh_mass, rayleigh_stiffness : alpha (1/s) and beta (s).
    tol : relative residual at which CG stops; max_iter : iteration cap.
    refresh_iterations : refactor the preconditioner at the current rotations when the running mean
        of CG iterations per step (over ~10 steps) exceeds this; refresh_min_steps : steps at least
        between two such refreshes.
    newton_tol : relative backward-Euler residual below which a step is accepted (module docstring);
        max_newton : Newton iterations at most after the linearised one (0: the linearised step only).
    """

    implicit_pressure = False     # the chambers' pressure is in ``external``, at the step's start (pneumatics)

    def __init__(self, mass, elasticity, fixed, dt: float, rayleigh_mass: float = 0.0,
                 rayleigh_stiffness: float = 0.0, tol: float = 1e-6, max_iter: int = 100,
                 refresh_iterations: float = 1.5, refresh_min_steps: int = 20, newton_tol: float = 3e-2,
                 max_newton: int = 4):
        if not dt > 0:
            raise ValueError(f'time step must be positive, got {dt}')
        if rayleigh_mass < 0 or rayleigh_stiffness < 0:
            raise ValueError('Rayleigh damping coefficients must be >= 0')
        self.h, self.alpha, self.beta = float(dt), float(rayleigh_mass), float(rayleigh_stiffness)
        self.elasticity = elasticity
        self.tol, self.max_iter = tol, max_iter
        self.refresh_iterations, self.refresh_min_steps = refresh_iterations, refresh_min_steps
        if not (newton_tol > 0 and max_newton >= 0):
            raise ValueError(f'need newton_tol > 0 and max_newton >= 0, got {newton_tol}, {max_newton}')
        self.newton_tol, self.max_newton = float(newton_tol), int(max_newton)
        self._start_force = None            # (x, f_el(x), evaluation count) the last residual check left
        self._mean_iterations, self._since_factor = 0.0, 0
        self.n = len(mass)
        self.free_nodes = np.flatnonzero(~np.asarray(fixed, bool))
        self.free = np.repeat(~np.asarray(fixed, bool), 3)
        self.m_dof = np.repeat(np.asarray(mass, float), 3)
        self.k_restraint = np.zeros(3 * self.n)     # diagonal K_s, N/m per DOF
        self.stats = SolverStats()
        self._dv = np.zeros(3 * self.n)
        self._K0 = elasticity.stiffness_matrix()
        self._K_factor, self._Rn_factor = self._K0, None     # the factor's stiffness and node rotations
        self._factorize()

    # --- the operator A = (1 + h alpha) M + (h beta + h^2) K + h^2 K_s -----------------
    @property
    def _c_mass(self):
        return 1.0 + self.h * self.alpha

    @property
    def _c_stiff(self):
        return self.h * self.beta + self.h * self.h

    def _apply(self, p_free: np.ndarray, start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(A p, K p); with ``start`` (the step's starting tangent states K_0), A is the Newton matrix
        c_m M + h beta K_0 + h^2 K + h^2 K_s, K the current tangent (module docstring)."""
        p = np.zeros((self.n, 3))
        p[self.free_nodes] = p_free.reshape(-1, 3)
        Kp = self.elasticity.stiffness_product(p)[self.free_nodes].reshape(-1)
        if start is None or not self.beta:
            return self._diag_free * p_free + self._c_stiff * Kp, Kp
        K0p = self.elasticity.stiffness_product(p, start)[self.free_nodes].reshape(-1)
        return self._diag_free * p_free + self.h * self.h * Kp + self.h * self.beta * K0p, Kp

    def _factorize(self):
        diag = self._c_mass * self.m_dof + self.h * self.h * self.k_restraint
        self._diag_free = diag[self.free]
        A = (self._c_stiff * self._K_factor + sp.diags(diag)).tocsr()[self.free][:, self.free]
        # single precision: a preconditioner needs no more, and its solves run 1.7x faster
        self._lu = spla.splu(A.tocsc().astype(np.float32), permc_spec='MMD_AT_PLUS_A',
                             diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
        self.stats.factorizations += 1
        self._since_factor = 0

    def _refresh(self, Rn_free: np.ndarray) -> None:
        """The factor made again at the element tangents of the last `forces` (and Rn_free, (F, 3, 3))."""
        self._K_factor = self.elasticity.stiffness_matrix(self.elasticity.tangent_state())
        self._Rn_factor = Rn_free.copy()
        self._factorize()
        self.stats.refreshes += 1
        self._mean_iterations = 0.0

    def set_restraint(self, k_restraint: np.ndarray) -> None:
        """Set the diagonal restraint stiffness K_s (3N,), N/m, and refactor the preconditioner."""
        k_restraint = np.asarray(k_restraint, float)
        if k_restraint.shape != (3 * self.n,) or np.any(k_restraint < 0):
            raise ValueError('restraint stiffness must be a non-negative (3N,) array')
        if np.array_equal(k_restraint, self.k_restraint):
            return
        self.k_restraint = k_restraint.copy()
        self._factorize()

    def _precondition(self, r_free: np.ndarray, Rn_free: np.ndarray) -> np.ndarray:
        local = np.einsum('nji,nj->ni', Rn_free, r_free.reshape(-1, 3))       # R_n^T r
        z = self._lu.solve(local.reshape(-1).astype(np.float32)).reshape(-1, 3)
        return np.einsum('nij,nj->ni', Rn_free, z).reshape(-1)                 # R_n z

    # --- one step ----------------------------------------------------------------------------
    def step(self, x: np.ndarray, v: np.ndarray, external) -> tuple[np.ndarray, np.ndarray]:
        """Advance (x, v) by one step; ``external(x)`` returns the non-elastic forces (N, 3), N.

        The restraint force -K_s (x - anchor) belongs in ``external``; its
        stiffness K_s must have been given to `set_restraint`. ``external`` must be
        affine in x (constant loads and the restraint springs).
        Returns the new positions and velocities (N, 3).
        """
        h, el, stats = self.h, self.elasticity, self.stats
        cached = self._start_force
        if cached is not None and cached[2] == el.evaluations and np.array_equal(cached[0], x):
            f_el = cached[1].reshape(-1, 3)                    # the state of x is the elasticity's already
        else:
            f_el = el.forces(x)                                # also updates the rotations and tangents
        f_ext = external(x)
        vf, x0 = v.reshape(-1), self._dv
        # The initial CG residual r0 = rhs - A x0 needs K twice (rhs has -h (beta + h) K v,
        # A x0 has (h beta + h^2) K x0); K is linear, so one product serves both:
        # r0 = h f - h alpha M v - h^2 K_s (v + x0) - c_m M x0 - K (h (beta + h) v + c_s x0).
        K_combo = el.stiffness_product((h * (self.beta + h) * vf + self._c_stiff * x0).reshape(-1, 3)).ravel()
        r0 = (h * (f_el + f_ext).reshape(-1) - h * self.alpha * self.m_dof * vf
              - h * h * self.k_restraint * (vf + x0) - self._c_mass * self.m_dof * x0 - K_combo)
        # CG stops at a residual small against the step's force impulses, not against the
        # right-hand side: near equilibrium that is a small difference of large forces, and a
        # relative test would chase round-off.
        scale = h * (np.linalg.norm(f_el.reshape(-1)[self.free]) + np.linalg.norm(f_ext.reshape(-1)[self.free]))
        Rn = el.node_rotations()[self.free_nodes]
        Q = Rn if self._Rn_factor is None else Rn @ np.transpose(self._Rn_factor, (0, 2, 1))
        dv, K_step = self._pcg(r0[self.free], x0[self.free], Q, scale, track=True)
        cg_iterations = stats.iterations
        self._dv[:] = 0.0
        self._dv[self.free] = dv
        v1 = vf + self._dv
        # K_0 v_1 for the damping term, with no product of its own: K_combo = c_s K_0 (v + x0) (the
        # coefficients of v and x0 are both h (beta + h)), and CG accumulates K_0 (dv - x0)
        K0v1 = np.zeros_like(v1)
        if self.beta:
            K0v1 = K_combo / self._c_stiff
            K0v1.reshape(-1, 3)[self.free_nodes] += K_step.reshape(-1, 3)
        x1, f1 = self._newton(x.reshape(-1), vf, v1, K0v1, external, Q, scale)
        v1 = (x1 - x.reshape(-1)) / h
        self._dv[:] = v1 - vf                                  # the next step's CG starts from this dv
        self._since_factor += 1
        self._mean_iterations += 0.1 * (cg_iterations - self._mean_iterations)
        if self._mean_iterations > self.refresh_iterations and self._since_factor >= self.refresh_min_steps:
            self._refresh(el.node_rotations()[self.free_nodes])
        x1 = x1.reshape(-1, 3)
        self._start_force = (x1, f1, el.evaluations)
        return x1, v1.reshape(-1, 3)

    def _newton(self, x, v, v1, K0v1, external, Q, scale):
        """Newton iterations with line search from the linearised step's v1 (module docstring); K0v1 =
        K_0 v1 on the free rows (the fixed rows are never used). Returns (x_1, f_el(x_1)), flattened, with
        the elasticity's state at x_1."""
        h, el, stats, free = self.h, self.elasticity, self.stats, self.free
        m = self.m_dof
        start = el.tangent_state() if self.max_newton and self.beta else None      # K_0, for the damping term

        def evaluate(v1, K0v1):
            x1 = x + h * v1
            f1 = el.forces(x1.reshape(-1, 3)).ravel()
            fe = external(x1.reshape(-1, 3)).ravel()
            r = h * (f1 + fe) - h * self.alpha * m * v1 - h * self.beta * K0v1 - m * (v1 - v)
            r[~free] = 0.0
            return x1, f1, fe, r, el.last_energy

        x1, f1, fe, r, e1 = evaluate(v1, K0v1)
        stats.newton = 0
        norm = np.linalg.norm(r)
        while norm > self.newton_tol * scale and stats.newton < self.max_newton:
            stats.newton += 1
            self._dv[:] = 0.0
            self._dv[free] = self._pcg(r[free], np.zeros(int(free.sum())), Q, scale, start)[0]
            delta = self._dv.copy()
            K0d = el.stiffness_product(delta.reshape(-1, 3), start).ravel() if self.beta else np.zeros_like(delta)
            slope = r @ delta                                      # -dPhi/dalpha at 0, > 0
            phi0 = 0.0
            step = 1.0
            for _ in range(10):
                vt, K0vt = v1 + step * delta, K0v1 + step * K0d
                xt, ft, fet, rt, et = evaluate(vt, K0vt)
                # Phi(vt) - Phi(v1): the quadratic terms exactly, the elastic energy, the affine work
                dphi = (0.5 * ((vt - v) @ (m * (vt - v)) - (v1 - v) @ (m * (v1 - v)))
                        + 0.5 * h * self.alpha * (vt @ (m * vt) - v1 @ (m * v1))
                        + 0.5 * h * self.beta * (vt @ K0vt - v1 @ K0v1)
                        + (et - e1) - 0.5 * (fet + fe) @ (xt - x1))
                if dphi <= phi0 - 1e-4 * step * slope:
                    break
                step *= 0.5
                stats.backtracks += 1
            v1, K0v1, x1, f1, fe, r, e1 = vt, K0vt, xt, ft, fet, rt, et
            norm = np.linalg.norm(r)
        stats.total_newton += stats.newton
        stats.newton_residual = norm / scale if scale else 0.0
        if norm > self.newton_tol * scale:
            stats.newton_not_converged += 1
        return x1, f1

    def _pcg(self, r: np.ndarray, x0: np.ndarray, Rn: np.ndarray, scale: float,
             start: np.ndarray | None = None, track: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Solve A x = b by preconditioned CG from x0, given the initial residual r = b - A x0.
        Returns x and, with ``track``, K (x - x0) (accumulated from the products CG makes anyway)."""
        stats = self.stats
        b_norm = max(scale, np.linalg.norm(r))
        Kx = np.zeros_like(x0) if track else None
        if b_norm == 0.0:
            stats.iterations, stats.residual = 0, 0.0
            stats.steps += 1
            return x0.copy(), Kx
        x = x0.copy()
        r = r.copy()
        z = self._precondition(r, Rn)
        p = z.copy()
        rz = r @ z
        k = 0
        res = np.linalg.norm(r) / b_norm
        while res > self.tol and k < self.max_iter:
            Ap, Kp = self._apply(p, start)
            alpha = rz / (p @ Ap)
            x += alpha * p
            if track:
                Kx += alpha * Kp
            r -= alpha * Ap
            res = np.linalg.norm(r) / b_norm
            k += 1
            if res <= self.tol:
                break
            z = self._precondition(r, Rn)
            rz_new = r @ z
            p = z + (rz_new / rz) * p
            rz = rz_new
        stats.iterations, stats.residual = k, res
        stats.total_iterations += k
        stats.steps += 1
        if res > self.tol:
            stats.not_converged += 1
        return x, Kx


def static_equilibrium(mass, elasticity, fixed, external, x0: np.ndarray, tol: float = 1e-10,
                       max_steps: int = 50, mixing: int = 0) -> tuple[np.ndarray, int]:
    """Positions x with elastic + external(x) forces in balance, from x0 (N, 3).

    Each iteration is a step of `ImplicitEuler` from rest with a long time
    step H = 100 s and no damping: x <- x + (M / H^2 + K)^-1 f(x), a Newton
    step on f(x) = 0 with the tangent stiffness (the mass term only
    regularises), followed by the step's own Newton iterations with line search
    where the material is nonlinear. Stops when the update is below ``tol`` times
    the largest displacement from x0 (or below 1e-15 m).

    A follower load (``external`` not affine in x: a pressure on a deforming chamber) has a stiffness the
    step does not see, so the iteration converges only linearly, slowly near a limit point; ``mixing`` > 0
    keeps the last ``mixing`` + 1 iterates (``mixing`` differences) and mixes them (Anderson acceleration:
    the combination of the last steps whose residual, update minus iterate, is smallest in least
    squares), which took a pressurised tube from ~180 iterations to ~25.

    Returns the positions and the number of iterations; RuntimeError if it
    does not converge within ``max_steps``.
    """
    solver = ImplicitEuler(mass, elasticity, fixed, dt=100.0, tol=1e-12, max_iter=500, refresh_min_steps=1)
    x, rest = x0.copy(), np.zeros_like(x0)
    iterates, updates = [], []          # x_k and G(x_k), flattened, the last ``mixing`` + 1
    for k in range(1, max_steps + 1):
        x_new, _ = solver.step(x, rest, external)
        update = np.abs(x_new - x).max()
        if update <= max(tol * np.abs(x_new - x0).max(), 1e-15):
            return x_new, k
        if mixing:
            iterates, updates = (iterates + [x.ravel()])[-mixing - 1:], (updates + [x_new.ravel()])[-mixing - 1:]
            if len(iterates) > 1:
                residuals = np.array(updates) - np.array(iterates)
                dR, dG = np.diff(residuals, axis=0).T, np.diff(np.array(updates), axis=0).T
                gamma = np.linalg.lstsq(dR, residuals[-1], rcond=None)[0]
                x_new = (updates[-1] - dG @ gamma).reshape(x.shape)
        x = x_new
    raise RuntimeError(f'static equilibrium not reached in {max_steps} iterations (last update {update:.3g} m)')
