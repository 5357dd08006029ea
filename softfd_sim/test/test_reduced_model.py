"""The hyper-reduced trunk (`softfd_sim.reduced_model`, stepped by `softfd_sim.reduced_trunk`): exact where it
must be, ECSW within its tolerance, files checked.

- Every cell and spring kept with weight 1, the sampled force and tangent are the Galerkin projections V^T f
  and V^T K V of the full `Elasticity` (rings included) to round-off.
- A full trajectory lying in the modes' span is a solution of the reduced equations (they are the full
  ones projected): the reduced trunk run from rest with modes fitted on that trajectory must retrace it,
  to the solvers' tolerances.
- The ECSW cells and springs reproduce the reduced force on the training snapshots within the fit's
  tolerance.
"""

import numpy as np
import pytest

from softfd_sim import npz_io, reduced_model
from softfd_sim.input_program import InputProgram
from softfd_sim.reduced_model import ReducedModel, SampledCells, SampledSprings
from softfd_sim.reduced_trunk import ReducedSolver, ReducedTrunk
from softfd_sim.trunk import TrunkSimulator, prototype_plant

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

MATERIAL, PNEUMATICS = prototype_plant()
PROGRAM = InputProgram.from_mapping({'type': 'sines', 'offset': 0.2, 'terms': [
    {'amplitude': 0.6, 'period': 1.0, 'phase': [0.0, 2.0944, 4.1888]}, {'amplitude': 0.3, 'period': 2.0}]})
STEPS = 40


def run(sim, steps=STEPS):
    sim.reset()
    X, Y = [], []
    for _ in range(steps):
        sim.step(PROGRAM(sim.time))
        X.append(sim.x.copy())
        Y.append(sim.end_effector()[:3])
    return np.array(X), np.array(Y)


@pytest.fixture(scope='module')
def full():
    """A converged full run: (simulator, positions (S, N, 3), tip (S, 3))."""
    sim = TrunkSimulator('default', material=MATERIAL, pneumatics=PNEUMATICS, solver_tol=1e-10)
    sim.solver.newton_tol, sim.solver.max_newton = 1e-9, 30
    X, Y = run(sim)
    return sim, X, Y


def every_cell(sim, V):
    n = len(sim.elasticity.cells)
    return ReducedModel(x_ref=sim.rest_shape.copy(), V=V, cells=np.arange(n), xi=np.ones(n), sigma=np.ones(1),
                        info={'cells_total': n})


def test_every_cell_gives_the_galerkin_projection_of_force_and_tangent(full):
    sim, X, _ = full
    V, _ = reduced_model.displacement_modes(X, sim.rest_shape, sim.node_mass, sim.mesh.fixed, r=12)
    solver = ReducedSolver(every_cell(sim, V), sim.elasticity, sim.dt)
    q = reduced_model.mass_projector(V, sim.node_mass) @ (X[-1] - sim.rest_shape).ravel()
    x = sim.rest_shape + (V.reshape(-1, 12) @ q).reshape(-1, 3)
    assert 0 < np.count_nonzero(sim.elasticity.rings.edge_forces(sim.elasticity.rings.edge_vectors(x))[0][:, 0])
    f_r, energy = solver.forces(q)
    K_r = solver.tangent(q)
    Vf = V.reshape(-1, 12)
    f = Vf.T @ sim.elasticity.forces(x).ravel()
    K = Vf.T @ np.stack([sim.elasticity.stiffness_product(V[:, :, j]).ravel() for j in range(12)], axis=1)
    np.testing.assert_allclose(f_r, f, rtol=0, atol=1e-10 * np.abs(f).max())
    np.testing.assert_allclose(K_r, 0.5 * (K + K.T), rtol=0, atol=1e-9 * np.abs(K).max())
    assert energy == pytest.approx(sim.elasticity.last_energy, rel=1e-12)


def test_a_trajectory_in_the_span_of_the_modes_is_retraced(full):
    """With the tangent made every step (``tangent_every`` 1: the full solver's damping) and the pressure at
    the step's start, the reduced equations are the full ones projected."""
    sim, X, Y = full
    V, sigma = reduced_model.displacement_modes(X, sim.rest_shape, sim.node_mass, sim.mesh.fixed,
                                                r=STEPS - 1)
    red = ReducedTrunk('default', MATERIAL, PNEUMATICS, model=every_cell(sim, V), newton_tol=1e-9,
                       tangent_every=1)
    red.solver.implicit_pressure = False        # the full solver's pressure, at the step's start: the same equations
    _, Y_red = run(red)
    motion = np.linalg.norm(Y - Y[0], axis=1).max()
    assert motion > 1e-3                                         # the input moves the tip by millimetres
    np.testing.assert_allclose(Y_red, Y, rtol=0, atol=1e-4 * motion)


def test_the_ecsw_cells_and_springs_reproduce_the_reduced_force_within_the_tolerance(full):
    sim, X, _ = full
    model = reduced_model.fit(sim, X, r=10, tol=0.02)
    assert 0 < len(model.cells) < len(sim.elasticity.cells) / 4
    assert 0 < len(model.springs) < len(sim.elasticity.rings.edges) / 4
    assert model.info['springs'] == len(model.springs)
    n, k = len(sim.elasticity.cells), len(sim.elasticity.rings.edges)
    VM = reduced_model.mass_projector(model.V, sim.node_mass)
    for sampled, exact in (
            (SampledCells(sim.elasticity, model.x_ref, model.V, model.cells, model.xi).cell_forces,
             SampledCells(sim.elasticity, model.x_ref, model.V, np.arange(n), np.ones(n)).cell_forces),
            (SampledSprings(sim.elasticity.rings, model.x_ref, model.V, model.springs, model.spring_xi).spring_forces,
             SampledSprings(sim.elasticity.rings, model.x_ref, model.V, np.arange(k), np.ones(k)).spring_forces)):
        errors = []
        for x in X:
            q = VM @ (x - model.x_ref).ravel()
            f = exact(q).sum(axis=1)
            if np.linalg.norm(f) > 0:
                errors.append((sampled(q).sum(axis=1) - f) / np.linalg.norm(f))
        assert len(errors) > STEPS / 2
        assert np.linalg.norm(errors) <= 0.02 * np.sqrt(len(errors)) * (1 + 1e-9)


def test_files_round_trip_and_a_model_for_another_mesh_or_rest_shape_is_refused(full, tmp_path):
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05, info={'plant': 'prototype'})
    path = tmp_path / 'trunk.reduced.npz'
    reduced_model.save(path, model, {'mesh': 'default'})
    back = reduced_model.load(path)
    for name in reduced_model.ARRAYS + reduced_model.SPRING_ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    assert back.info['plant'] == 'prototype' and back.info['mesh'] == 'default' and back.info['r'] == 5
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(npz_io.FileFormatError, match='not a readable .npz'):
        reduced_model.load(path)
    with pytest.raises(ValueError, match='the reduced model is for a mesh of 1023 nodes'):
        ReducedTrunk('medium', MATERIAL, PNEUMATICS, model=model)
    with pytest.raises(ValueError, match=r'out of balance here by [0-9.e-]+ N, a node weighs at most'):
        ReducedTrunk('default', model=model)                    # the legacy plant


def test_a_version_1_file_without_a_spring_sample_sums_every_spring(full, tmp_path):
    """Files written before the springs were sampled (version 1) load with every spring at weight 1."""
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05)
    path = tmp_path / 'v1.reduced.npz'
    npz_io.save(path, reduced_model.KIND, 1, {name: getattr(model, name) for name in reduced_model.ARRAYS},
                model.info)
    back = reduced_model.load(path)
    assert back.springs is None and back.spring_xi is None
    red = ReducedTrunk('default', MATERIAL, PNEUMATICS, model=back)
    assert len(red.solver.springs[4]) == len(sim.elasticity.rings.edges)


def test_the_reduced_trunk_starts_at_its_balanced_reference_and_steps_in_the_modes(full):
    """The reduced trunk starts at the model's reference shape (checked in balance, not solved for), its
    state is q, w; the full positions are made on demand, a step from the state the solver left (its
    force kept) is the step from a fresh projection, to round-off, and a run after a reset is a new trunk's."""
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05)
    red = ReducedTrunk('default', MATERIAL, PNEUMATICS, model=model)
    np.testing.assert_array_equal(red.rest_shape, model.x_ref)
    np.testing.assert_array_equal(red.q, np.zeros(5))
    tips = {}
    for label in ('kept', 'fresh'):
        red.reset()
        tip = []
        for _ in range(20):
            if label == 'fresh':
                red.solver._start = None
            red.step(PROGRAM(red.time))
            tip.append(red.end_effector()[:3])
        tips[label] = np.array(tip)
    np.testing.assert_allclose(tips['kept'], tips['fresh'], rtol=0, atol=1e-12)
    new = ReducedTrunk('default', MATERIAL, PNEUMATICS, model=model)           # a reset trunk is a new one
    red.reset()
    for _ in range(20):
        new.step(PROGRAM(new.time))
        red.step(PROGRAM(red.time))
    np.testing.assert_array_equal(red.q, new.q)
    np.testing.assert_allclose(red.x, model.x_ref + np.einsum('nir,r->ni', model.V, red.q), rtol=0, atol=1e-15)


def test_bad_models_and_restraints_raise(full):
    sim, X, _ = full
    V, _ = reduced_model.displacement_modes(X, sim.rest_shape, sim.node_mass, sim.mesh.fixed, r=3)
    with pytest.raises(ValueError, match='positive weights'):
        ReducedModel(x_ref=sim.rest_shape, V=V, cells=np.array([0, 1]), xi=np.array([1.0, -1.0]),
                     sigma=np.ones(1))
    with pytest.raises(ValueError, match='give either a mode count r or an energy fraction'):
        reduced_model.displacement_modes(X, sim.rest_shape, sim.node_mass, sim.mesh.fixed)
    with pytest.raises(ValueError, match="the snapshots' rank"):
        reduced_model.displacement_modes(X[:3], sim.rest_shape, sim.node_mass, sim.mesh.fixed, r=5)
    with pytest.raises(ValueError, match='tangent_every >= 1'):
        ReducedSolver(every_cell(sim, V), sim.elasticity, sim.dt, tangent_every=0)


def test_a_stuck_segment_is_restrained_in_the_modes_towards_where_it_stuck(full):
    """The restraint of a stuck segment (`TrunkSimulator.gripped_nodes`) in the modes: V^T K_s V, and a force
    that vanishes where the segment stuck (the anchor is the shape at the onset: V^T K_s (anchor - x_ref) =
    V^T K_s V q_onset); cleared, both are zero again."""
    from softfd_sim.faults import Fault, FaultType
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05)
    red = ReducedTrunk('default', MATERIAL, PNEUMATICS, model=model)
    for _ in range(10):
        red.step(PROGRAM(red.time))
    q_onset = red.q.copy()
    red.inject_fault(Fault(FaultType.SEGMENT_STUCK, 1, 1.0, red.time))
    k = red._k_restraint.reshape(-1)
    assert np.count_nonzero(k) > 0
    Vf = model.V.reshape(-1, 5)
    np.testing.assert_allclose(red.solver.K_s, Vf.T @ (k[:, None] * Vf), rtol=1e-12, atol=0)
    np.testing.assert_allclose(red._restraint_force, red.solver.K_s @ q_onset, rtol=1e-9,
                               atol=1e-9 * np.abs(red._restraint_force).max())
    red.clear_faults()
    assert not red.solver.K_s.any() and not red._restraint_force.any()


def test_the_packaged_reduced_trunk_holds_issue_14s_targets_and_refuses_another_mesh():
    """softfd_sim.PROTOTYPE_REDUCED_MODEL, the demo's plant (the converged quadratic trunk in 30 modes): the
    full command held 10 s from rest lifts the tip 50-70 mm (the full quadratic plant's equilibrium: 68.2 mm,
    BENCHMARKS.md session 18); one chamber moves it >= 30 mm sideways, away from that chamber, the three
    120 deg apart within 5 deg. On the linear mesh the file is refused, naming the parameter."""
    from softfd_sim import PROTOTYPE_REDUCED_MODEL
    from softfd_sim.sim_driver import DriverConfig, simulator
    sim = simulator(DriverConfig(element_order=2, reduced_model=str(PROTOTYPE_REDUCED_MODEL)))
    rest = sim.rest_shape[sim.mesh.cap_top].mean(axis=0)
    moved = []
    for u in np.vstack([np.ones(3), np.eye(3)]):
        sim.reset()
        for _ in range(1000):
            sim.step(u)
        assert sim.solver.inverted == 0
        moved.append(sim.end_effector()[:3] - rest)
    lift, sideways = moved[0][2], np.array(moved[1:])
    assert 0.050 <= lift <= 0.070, f'{lift * 1e3:.1f} mm'
    assert np.all(np.hypot(sideways[:, 0], sideways[:, 1]) >= 0.030), sideways
    azimuth = np.degrees(np.arctan2(sideways[:, 1], sideways[:, 0]))
    for i in range(3):
        assert abs((azimuth[i] - (120 * i + 180) + 180) % 360 - 180) < 5.0, azimuth
    with pytest.raises(ValueError, match='parameter reduced_model: '):
        simulator(DriverConfig(reduced_model=str(PROTOTYPE_REDUCED_MODEL)))


def test_the_converged_trunk_under_vacuum_steps_smoothly_with_the_pressure_at_the_steps_end():
    """Two chambers pumped down while the third inflates: the converged trunk's walls buckle, soft against
    the air. With the chambers' pressure taken at the step's end (the reduced solver's) the pressure and
    the tip move smoothly and no chamber is pulled below the vacuum pump's limit by more than its volume's
    growth can; with it taken at the step's start (explicit: `implicit_pressure` off) the pressure
    alternates from step to step by tens of kPa. Where the pressure is smooth (inflation) the two agree."""
    from softfd_sim import PROTOTYPE_REDUCED_MODEL
    from softfd_sim.sim_driver import DriverConfig, simulator

    def run(program, steps, implicit=True):
        sim = simulator(DriverConfig(element_order=2, reduced_model=str(PROTOTYPE_REDUCED_MODEL)))
        if not implicit:
            sim.solver.implicit_pressure = False
        tip, gauge = [], []
        for _ in range(steps):
            sim.step(program(sim.time))
            tip.append(sim.end_effector()[:3])
            gauge.append(sim.gauge_pressure())
        return np.array(tip), np.array(gauge), sim.pneumatics

    def vacuum(t):
        return np.array([-1.0, -1.0, 1.0]) if t < 1.0 else np.array([-0.5, -0.3, 0.2])

    tip, gauge, pneumatics = run(vacuum, 300)
    assert np.abs(np.diff(gauge, 2, axis=0)).max() < 2e3                  # Pa per step^2
    assert np.abs(np.diff(tip, 2, axis=0)).max() < 0.5e-3                 # m per step^2
    assert gauge.min() > 1.2 * pneumatics.vacuum_pressure
    _, explicit, _ = run(vacuum, 300, implicit=False)
    assert np.abs(np.diff(explicit, 2, axis=0)).max() > 2e4
    inflated, _, _ = run(lambda t: np.ones(3), 100)
    inflated_explicit, _, _ = run(lambda t: np.ones(3), 100, implicit=False)
    rise = inflated[-1, 2] - inflated[0, 2]      # the two differ by the pressure's change over a step
    assert np.abs(inflated - inflated_explicit).max() < 0.03 * rise


def test_the_modal_volumes_are_the_chambers_volumes_and_gradients_exactly():
    """A closed surface's volume is a cubic polynomial in its nodes' positions: in any modes V and at any q,
    `ModalVolumes` gives the chambers' volumes of x_ref + V q and their gradients V^T dV_i/dx to round-off."""
    from softfd_sim.mesh import build_trunk_mesh
    from softfd_sim.pneumatics import ChamberSurfaces
    from softfd_sim.reduced_trunk import ModalVolumes
    mesh = build_trunk_mesh(resolution='default')
    surfaces = ChamberSurfaces(mesh.chamber_faces, mesh.n_nodes)
    rng = np.random.default_rng(7)
    V = rng.standard_normal((mesh.n_nodes, 3, 6)) * 1e-3
    volumes = ModalVolumes(surfaces, mesh.nodes, V)
    for scale in (0.0, 1.0, 5.0):                        # up to displacements of ~10 mm, the chambers' size
        q = rng.standard_normal(6) * scale
        x = mesh.nodes + np.einsum('nir,r->ni', V, q)
        volume, area = surfaces.volumes_and_areas(x)
        exact = np.einsum('cnd,ndr->cr', surfaces.volume_gradients(area), V)
        V_q, g_q = volumes(q)
        np.testing.assert_allclose(V_q, volume, rtol=1e-12, atol=0)
        np.testing.assert_allclose(g_q, exact, rtol=0, atol=1e-12 * np.abs(exact).max())


def test_the_reduced_outputs_are_those_of_the_reconstructed_positions(full):
    """End effector, cap pose, markers, chamber volumes and gauge pressures in closed form are the full
    simulator's outputs of the positions x_ref + V q and velocities V w."""
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05)
    red = ReducedTrunk('default', MATERIAL, PNEUMATICS, model=model)
    for _ in range(15):
        red.step(PROGRAM(red.time))
    as_full = TrunkSimulator.__new__(TrunkSimulator)      # the base class's outputs on the same arrays
    as_full.__dict__.update({k: v for k, v in red.__dict__.items()})
    as_full.x, as_full.v = red.x, red.v
    np.testing.assert_allclose(red.end_effector(), as_full.end_effector(), rtol=0, atol=1e-15)
    for a, b in zip(red.cap_pose(), as_full.cap_pose()):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)
    np.testing.assert_allclose(red.markers(), as_full.markers(), rtol=0, atol=1e-13)
    np.testing.assert_allclose(red.chamber_volume(), red.chambers.volumes(red.x), rtol=1e-12, atol=0)
    np.testing.assert_allclose(red.gauge_pressure(), as_full.gauge_pressure(), rtol=1e-9, atol=1e-6)


def test_the_secant_update_meets_the_step_it_learns_from_and_keeps_the_tangent_positive_definite():
    """BFGS (`reduced_kernels.secant_update`): afterwards K s = y, K stays symmetric positive definite and is
    unchanged on directions K-orthogonal to s; a step without positive curvature (y.s <= 0) or of zero length
    leaves K as it was."""
    from softfd_sim.reduced_kernels import secant_update
    rng = np.random.default_rng(3)
    A = rng.standard_normal((8, 8))
    K0 = A @ A.T + 8 * np.eye(8)
    s = rng.standard_normal(8)
    y = (K0 + np.diag(rng.uniform(0.0, 5.0, 8))) @ s            # a stiffer tangent along the step
    K = K0.copy()
    assert secant_update(K, s, y)
    np.testing.assert_allclose(K @ s, y, rtol=1e-12)
    np.testing.assert_allclose(K, K.T, rtol=0, atol=1e-12 * np.abs(K).max())
    assert np.linalg.eigvalsh(K).min() > 0
    N = np.stack([K0 @ s, y], axis=1)                             # d with s.K0 d = 0 and y.d = 0
    d = rng.standard_normal(8)
    d -= N @ np.linalg.lstsq(N, d, rcond=None)[0]
    np.testing.assert_allclose(K @ d, K0 @ d, rtol=1e-10)
    for bad in (-y, np.zeros(8)):
        K = K0.copy()
        assert not secant_update(K, s, bad)
        np.testing.assert_array_equal(K, K0)
    K = K0.copy()
    assert not secant_update(K, np.zeros(8), y)
    np.testing.assert_array_equal(K, K0)


def test_the_newton_matrix_solve_is_lapacks_and_falls_back_where_it_is_not_positive_definite():
    from softfd_sim.reduced_kernels import _spd_solve
    rng = np.random.default_rng(4)
    A = rng.standard_normal((30, 30))
    b = rng.standard_normal(30)
    spd = A @ A.T + np.eye(30)
    np.testing.assert_allclose(_spd_solve(spd, b), np.linalg.solve(spd, b), rtol=1e-10)
    indefinite = spd - 2 * np.linalg.eigvalsh(spd).max() * np.outer(A[0], A[0]) / (A[0] @ A[0])
    np.testing.assert_allclose(_spd_solve(indefinite, b), np.linalg.solve(indefinite, b), rtol=1e-10)


def test_a_step_that_fails_on_an_updated_tangent_is_taken_again_on_a_new_one(full):
    """With the tangent made wrong (a hundred times too stiff) and one Newton iteration allowed, the step
    cannot converge on it: the solver assembles a new tangent at the step's start, takes the step again,
    converges, and ends where a solver with a fresh tangent ends."""
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05)
    runs = {}
    for label in ('wrong', 'fresh'):
        red = ReducedTrunk('default', MATERIAL, PNEUMATICS, model=model, max_newton=1)
        for _ in range(10):
            red.step(PROGRAM(red.time))
        solver = red.solver
        if label == 'wrong':
            solver.K_t *= 100.0
            solver._age = 1
        else:
            solver._age = None
        refreshes, made = solver.stats.refreshes, solver.stats.factorizations
        red.step(PROGRAM(red.time))
        assert solver.stats.newton_residual <= solver.newton_tol
        runs[label] = (red.q.copy(), solver.stats.refreshes - refreshes, solver.stats.factorizations - made)
    assert runs['wrong'][1:] == (1, 1) and runs['fresh'][1:] == (0, 1)
    np.testing.assert_allclose(runs['wrong'][0], runs['fresh'][0], rtol=0, atol=1e-12 * np.abs(runs['fresh'][0]).max())
