"""The trunk model's behaviour held against physics: energy, symmetry, robustness, faults, outputs."""

import numpy as np
import pytest

from softfd_sim.faults import Fault, FaultType
from softfd_sim.pneumatics import PneumaticParams
from softfd_sim.trunk import MaterialParams, TrunkSimulator

UNDAMPED = MaterialParams(rayleigh_mass=0.0, rayleigh_stiffness=0.0)
SEALED = PneumaticParams(leak_conductance=0.0)     # closed valves then hold the air exactly


def run(sim, u, seconds):
    for _ in range(int(round(seconds / sim.dt))):
        sim.step(u)


def total_energy(sim):
    return sum(sim.energy().values())


def release_energy(dt, material, seconds=1.2):
    """Inflate two chambers for 0.3 s, close the valves, record total energy until `seconds`."""
    sim = TrunkSimulator('default', material=material, pneumatics=SEALED, dt=dt, solver_tol=1e-12)
    run(sim, [1.0, 1.0, 0.0], 0.3)
    t, energy = [], []
    while sim.time < seconds - 1e-9:
        sim.step([0.0, 0.0, 0.0])
        t.append(sim.time)
        energy.append(total_energy(sim))
    return np.array(t), np.array(energy)


@pytest.mark.slow
def test_undamped_energy_never_grows_and_its_loss_is_backward_eulers():
    """Backward Euler dissipates, never adds, energy; its loss rate for a mode of frequency w
    is about w^2 h, so halving the step about halves the decay rate."""
    rates = []
    for dt in (0.01, 0.005):
        t, energy = release_energy(dt, UNDAMPED)
        assert np.all(np.diff(energy) <= 1e-12 * np.abs(energy).max()), 'energy grew in a step'
        excess = energy - energy[-1]
        i, j = np.searchsorted(t, 0.32), np.searchsorted(t, 0.42)
        rates.append(-np.log(excess[j] / excess[i]) / (t[j] - t[i]))
    assert 1.5 < rates[0] / rates[1] < 3.0


def test_damped_energy_decays_monotonically_after_the_input_stops():
    _, energy = release_energy(0.01, MaterialParams(), seconds=1.0)
    assert np.all(np.diff(energy) <= 1e-12 * np.abs(energy).max())
    excess = energy - energy[-1]
    assert excess[10] < 0.05 * excess[0]


@pytest.fixture(scope='module')
def single_chamber_responses():
    """Tip displacement (3,) after 1 s of full inflation of each chamber alone (exact solves)."""
    out = []
    for i in range(3):
        sim = TrunkSimulator('default', solver_tol=1e-11)
        u = np.zeros(3)
        u[i] = 1.0
        start = sim.end_effector()[:3]
        run(sim, u, 1.0)
        out.append(sim.end_effector()[:3] - start)
    return np.array(out)


def test_equal_inflation_extends_vertically():
    sim = TrunkSimulator('default', solver_tol=1e-11)
    start = sim.end_effector()[:3]
    run(sim, [1.0, 1.0, 1.0], 1.0)
    d = sim.end_effector()[:3] - start
    assert d[2] > 1e-3, 'inflating every chamber lengthens the trunk'
    # the mesh is exactly symmetric under 120 deg rotations: only round-off moves the tip sideways
    assert np.hypot(d[0], d[1]) < 1e-9 * d[2]


def test_one_chamber_bends_the_tip_away_and_the_three_responses_are_120_degrees_apart(single_chamber_responses):
    d = single_chamber_responses
    azimuth = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    for i in range(3):
        assert d[i, 2] > 0, 'the inflated segment lengthens'
        away = (azimuth[i] - (120 * i + 180) + 180) % 360 - 180
        # away from segment i (its axis at 120 i deg); the cross-section mesh is rotationally,
        # not mirror, symmetric, which leaves a small sideways component at this resolution
        assert abs(away) < 5.0, f'chamber {i} bends towards {azimuth[i]:.1f} deg'
    np.testing.assert_allclose(np.diff(azimuth) % 360, [120.0, 120.0], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), np.linalg.norm(d[0]), rtol=1e-8)


@pytest.mark.slow
def test_long_run_at_maximal_and_random_inputs_stays_valid():
    sim = TrunkSimulator('default')
    rng = np.random.default_rng(0)
    schedule = [np.ones(3)] * 150 + [-np.ones(3)] * 100 + [np.array([1.0, -1.0, 1.0])] * 100
    schedule += [u for u in rng.uniform(-1, 1, size=(25, 3)) for _ in range(20)]     # 20 steps each
    worst_inverted, worst_energy_ratio = 0, 0.0
    for k, u in enumerate(schedule):
        sim.step(u)
        worst_inverted = max(worst_inverted, sim.elasticity.inverted)
        if k % 50 == 0:
            e = sim.energy()
            # bounded by what the pumps can have done: air at no more than the stall pressure
            # expanding the chambers does less work than p_stall * V
            bound = sim.pneumatics.stall_pressure * sim.chamber_volume().sum()
            worst_energy_ratio = max(worst_energy_ratio, (e['kinetic'] + e['elastic']) / bound)
    assert np.all(np.isfinite(sim.x)) and worst_inverted == 0
    assert worst_energy_ratio < 1.0
    p = sim.gauge_pressure()
    assert np.all(p < sim.pneumatics.stall_pressure) and np.all(p > sim.pneumatics.vacuum_pressure - 1e3)


def test_non_finite_or_misshapen_commands_are_rejected():
    sim = TrunkSimulator('default')
    for bad in ([np.nan, 0, 0], [0, 0], [0, np.inf, 0]):
        with pytest.raises(ValueError, match='3 finite numbers'):
            sim.step(bad)
    assert sim.steps == 0


def test_tube_blocked_freezes_the_chambers_air():
    sim = TrunkSimulator('default')
    sim.inject_fault(Fault(FaultType.TUBE_BLOCKED, segment=0, onset=0.5))
    run(sim, [1.0, 0.0, 0.0], 0.5)
    mass_at_onset = sim.air_mass[0]
    run(sim, [1.0, 0.0, 0.0], 0.5)
    assert sim.air_mass[0] == mass_at_onset
    healthy = TrunkSimulator('default')
    run(healthy, [1.0, 0.0, 0.0], 1.0)
    assert healthy.gauge_pressure()[0] > sim.gauge_pressure()[0] + 5e3


def test_stuck_segment_is_held_where_it_was():
    healthy, stuck = TrunkSimulator('default'), TrunkSimulator('default')
    stuck.inject_fault(Fault(FaultType.SEGMENT_STUCK, segment=0))
    gripped = stuck.gripped_nodes(0)
    for sim in (healthy, stuck):
        run(sim, [1.0, 0.0, 0.0], 1.0)
    moved = np.linalg.norm(stuck.x[gripped] - stuck.mesh.nodes[gripped], axis=1).max()
    free_tip = np.linalg.norm(healthy.end_effector()[:3] - healthy.mesh.nodes[healthy.mesh.cap_top].mean(0))
    held_tip = np.linalg.norm(stuck.end_effector()[:3] - stuck.mesh.nodes[stuck.mesh.cap_top].mean(0))
    # a clamp of 2 MN/m spread over the gripped surface: the wall still bulges a little
    # under the chamber pressure, the segment no longer extends or bends
    assert moved < 0.5e-3
    assert held_tip < 0.1 * free_tip
    stuck.clear_faults(FaultType.SEGMENT_STUCK, 0)
    run(stuck, [1.0, 0.0, 0.0], 0.5)
    assert np.linalg.norm(stuck.x[gripped] - stuck.mesh.nodes[gripped], axis=1).max() > 3 * moved


def test_supply_overvoltage_makes_the_pumps_stronger():
    nominal, boosted = TrunkSimulator('default'), TrunkSimulator('default')
    boosted.inject_fault(Fault(FaultType.SUPPLY_OVERVOLTAGE, magnitude=1.5))
    for sim in (nominal, boosted):
        run(sim, [1.0, 0.0, -1.0], 1.0)
    # inflating: 1.5x flow, so markedly higher pressure; deflating: deeper vacuum
    assert boosted.gauge_pressure()[0] > 1.3 * nominal.gauge_pressure()[0]
    assert boosted.gauge_pressure()[2] < nominal.gauge_pressure()[2]


def test_outputs_follow_the_cap():
    sim = TrunkSimulator('default')
    rest_markers = sim.markers()
    # at rest (settled under gravity, symmetric) the cap is level: markers = template + tip, to a micron
    np.testing.assert_allclose(rest_markers, sim.markers_local + sim.end_effector()[:3], atol=1e-6)
    run(sim, [1.0, 0.0, 0.0], 0.5)
    y = sim.end_effector()
    top = sim.mesh.cap_top
    np.testing.assert_allclose(y, np.r_[sim.x[top].mean(0), sim.v[top].mean(0)])
    m = sim.markers()
    distances = lambda p: np.linalg.norm(p[:, None] - p[None], axis=2)   # noqa: E731
    np.testing.assert_allclose(distances(m), distances(rest_markers), atol=1e-12)   # rigid
    R, origin = sim.cap_pose()
    np.testing.assert_allclose(origin, y[:3], atol=2e-5)    # the cap is stiff, not rigid
    assert R[2, 2] < 1.0 - 1e-6, 'the cap tilts as the trunk bends'


def test_reset_returns_to_rest():
    sim = TrunkSimulator('default')
    sim.inject_fault(Fault(FaultType.SUPPLY_OVERVOLTAGE))
    run(sim, [1.0, 0.5, 0.0], 0.2)
    sim.reset()
    assert sim.time == 0.0 and not sim.faults.active
    np.testing.assert_array_equal(sim.x, TrunkSimulator('default').x)
    np.testing.assert_allclose(sim.gauge_pressure(), 0.0, atol=1e-9)


def test_the_trunk_starts_at_rest_under_gravity():
    sim = TrunkSimulator('default', solver_tol=1e-10)
    sag = sim.mesh.nodes[sim.mesh.cap_top, 2].mean() - sim.end_effector()[2]
    # a silicone column under its own weight and the cap's: about rho g L^2 / (2 E) = 0.12 mm
    assert 0.02e-3 < sag < 0.3e-3
    start = sim.end_effector()
    run(sim, [0.0, 0.0, 0.0], 0.2)
    assert np.abs(sim.end_effector() - start).max() < 1e-7, 'no start-up transient'


@pytest.mark.slow
def test_a_preconditioner_refreshed_at_the_bent_shape_leaves_the_motion_unchanged():
    """Refactoring the CG preconditioner at the current rotations changes only how the step's linear
    system is solved: the motion agrees with the never-refreshed solver to the CG tolerance."""
    sims = [TrunkSimulator('default', solver_tol=1e-10) for _ in range(2)]
    sims[0].solver.refresh_iterations = float('inf')      # never
    sims[1].solver.refresh_iterations = 0.0               # whenever allowed: every 20 steps
    tips = [[], []]
    for k in range(120):                                  # bend hard one way, then the other
        u = [1.0, 0.0, 0.0] if k < 60 else [0.0, 1.0, 1.0]
        for sim, tip in zip(sims, tips):
            sim.step(u)
            tip.append(sim.end_effector()[:3])
    assert sims[0].solver.stats.refreshes == 0 and sims[1].solver.stats.refreshes == 6
    tips = np.array(tips)
    assert np.ptp(tips[0], axis=0).max() > 2e-3           # it moved millimetres
    np.testing.assert_allclose(tips[1], tips[0], rtol=0, atol=1e-9)
    # the factor at the bent shape preconditions the bent trunk at least as well as the rest one
    assert sims[1].solver.stats.total_iterations <= sims[0].solver.stats.total_iterations
