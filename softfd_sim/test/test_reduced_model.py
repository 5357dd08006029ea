"""The hyper-reduced trunk (`softfd_sim.reduced_model`): exact where it must be, ECSW within its
tolerance, files checked.

- Every cell kept with weight 1, the sampled force and tangent are the Galerkin projections V^T f and
  V^T K V of the full `Elasticity` (rings included) to round-off.
- A full trajectory lying in the modes' span is a solution of the reduced equations (they are the full
  ones projected): the reduced model run from rest with modes fitted on that trajectory must retrace it,
  to the solvers' tolerances.
- The ECSW cells reproduce the reduced force on the training snapshots within the fit's tolerance.
"""

import numpy as np
import pytest

from softfd_sim import npz_io, reduced_model
from softfd_sim.input_program import InputProgram
from softfd_sim.reduced_model import ReducedModel, SampledElasticity
from softfd_sim.trunk import TrunkSimulator, prototype_plant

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
    solver = reduced_model.ReducedImplicitEuler(every_cell(sim, V), sim.elasticity, sim.node_mass, sim.dt)
    q = solver.project(X[-1])
    x = solver.positions(q)
    assert 0 < np.count_nonzero(sim.elasticity.rings.edge_forces(sim.elasticity.rings.edge_vectors(x))[0][:, 0])
    f_r, K_r, energy = solver.sampled.evaluate(q)
    Vf = V.reshape(-1, 12)
    f = Vf.T @ sim.elasticity.forces(x).ravel()
    K = Vf.T @ np.stack([sim.elasticity.stiffness_product(V[:, :, j]).ravel() for j in range(12)], axis=1)
    np.testing.assert_allclose(f_r, f, rtol=0, atol=1e-10 * np.abs(f).max())
    np.testing.assert_allclose(K_r, 0.5 * (K + K.T), rtol=0, atol=1e-10 * np.abs(K).max())
    assert energy == pytest.approx(sim.elasticity.last_energy, rel=1e-12)


def test_a_trajectory_in_the_span_of_the_modes_is_retraced(full):
    sim, X, Y = full
    V, sigma = reduced_model.displacement_modes(X, sim.rest_shape, sim.node_mass, sim.mesh.fixed,
                                                r=STEPS - 1)
    red = TrunkSimulator('default', material=MATERIAL, pneumatics=PNEUMATICS)
    red.use_reduced_model(every_cell(red, V), newton_tol=1e-9)
    red.solver.implicit_pressure = False        # the full solver's pressure, at the step's start: the same equations
    _, Y_red = run(red)
    motion = np.linalg.norm(Y - Y[0], axis=1).max()
    assert motion > 1e-3                                         # the input moves the tip by millimetres
    np.testing.assert_allclose(Y_red, Y, rtol=0, atol=1e-4 * motion)


def test_the_ecsw_cells_reproduce_the_reduced_force_within_the_tolerance(full):
    sim, X, _ = full
    model = reduced_model.fit(sim, X, r=10, tol=0.02)
    assert 0 < len(model.cells) < len(sim.elasticity.cells) / 4
    sampled = SampledElasticity(sim.elasticity, model.x_ref, model.V, model.cells, model.xi, with_rings=False)
    n = len(sim.elasticity.cells)
    exact = SampledElasticity(sim.elasticity, model.x_ref, model.V, np.arange(n), np.ones(n), with_rings=False)
    VM = reduced_model.mass_projector(model.V, sim.node_mass)
    errors, norms = [], []
    for x in X:
        q = VM @ (x - model.x_ref).ravel()
        f = exact.evaluate(q, tangent=False)[0]
        errors.append((sampled.evaluate(q, tangent=False)[0] - f) / np.linalg.norm(f))
        norms.append(1.0)
    assert np.linalg.norm(errors) <= 0.02 * np.linalg.norm(norms) * (1 + 1e-9)


def test_files_round_trip_and_a_model_for_another_mesh_or_rest_shape_is_refused(full, tmp_path):
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05, info={'plant': 'prototype'})
    path = tmp_path / 'trunk.reduced.npz'
    reduced_model.save(path, model, {'mesh': 'default'})
    back = reduced_model.load(path)
    for name in reduced_model.ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(model, name))
    assert back.info['plant'] == 'prototype' and back.info['mesh'] == 'default' and back.info['r'] == 5
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    with pytest.raises(npz_io.FileFormatError, match='not a readable .npz'):
        reduced_model.load(path)
    other = TrunkSimulator('medium', material=MATERIAL, pneumatics=PNEUMATICS)
    with pytest.raises(ValueError, match='the reduced model is for a mesh of 1023 nodes'):
        other.use_reduced_model(model)
    legacy = TrunkSimulator('default')
    with pytest.raises(ValueError, match='fitted on another rest shape'):
        legacy.use_reduced_model(model)


def test_a_simulator_built_on_a_reduced_model_starts_at_its_balanced_reference(full):
    """Given the model at construction, the simulator starts at the model's reference shape (checked in
    balance, not solved for) and steps as one switched to the model later; another plant's gravity and
    stiffness leave that shape out of balance: refused, with the residual."""
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05)
    switched = TrunkSimulator('default', material=MATERIAL, pneumatics=PNEUMATICS)
    switched.use_reduced_model(model)
    built = TrunkSimulator('default', material=MATERIAL, pneumatics=PNEUMATICS, reduced_model=model)
    assert isinstance(built.solver, reduced_model.ReducedImplicitEuler)
    np.testing.assert_array_equal(built.rest_shape, model.x_ref)
    np.testing.assert_allclose(run(built, 10)[1], run(switched, 10)[1], rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match=r'out of balance here by [0-9.e-]+ N, a node weighs at most'):
        TrunkSimulator('default', reduced_model=model)          # the legacy plant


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
    solver = reduced_model.ReducedImplicitEuler(every_cell(sim, V), sim.elasticity, sim.node_mass, sim.dt)
    with pytest.raises(ValueError, match='non-negative'):
        solver.set_restraint(-np.ones(3 * sim.mesh.n_nodes))
    k = np.zeros(3 * sim.mesh.n_nodes)
    k[300:330] = 5.0
    solver.set_restraint(k)
    Vf = V.reshape(-1, 3)
    np.testing.assert_allclose(solver.K_s, Vf.T @ np.diag(k) @ Vf, rtol=1e-12, atol=0)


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
        assert sim.elasticity.inverted == 0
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


def test_a_step_from_the_state_the_solver_left_reuses_its_force_and_matches_a_fresh_projection(full):
    """The reduced force at a step's start is the last step's end force when the simulator hands the
    solver back the state it returned (the usual case): one sampled evaluation fewer per step (the check
    once compared re-projected coordinates, which differ from the kept ones in the last bits, and never
    hit). The trajectory is that of a solver made to project every step afresh, to round-off."""
    sim, X, _ = full
    model = reduced_model.fit(sim, X[::4], r=5, tol=0.05)
    counted = {}
    for label in ('kept', 'fresh'):
        red = TrunkSimulator('default', material=MATERIAL, pneumatics=PNEUMATICS, reduced_model=model)
        evaluate, calls = red.solver.sampled.evaluate, []
        red.solver.sampled.evaluate = lambda q, evaluate=evaluate, calls=calls: calls.append(1) or evaluate(q)
        tips = []
        for _ in range(20):
            if label == 'fresh':
                red.solver._cache = None
            red.step(PROGRAM(red.time))
            tips.append(red.end_effector()[:3])
        counted[label] = (len(calls), np.array(tips), red.solver.stats.total_newton + red.solver.stats.backtracks)
    (kept, tip_kept, extra_kept), (fresh, tip_fresh, extra_fresh) = counted['kept'], counted['fresh']
    np.testing.assert_allclose(tip_kept, tip_fresh, rtol=0, atol=1e-12)
    # per step: the first iterate (none from rest: the first step evaluates its start instead), one per
    # Newton iteration and halving, and the start's when it is not kept
    assert kept == 20 + extra_kept
    assert fresh == 20 + 19 + extra_fresh
