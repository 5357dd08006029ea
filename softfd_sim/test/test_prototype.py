"""The prototype-scale plant (`prototype_plant`: hyperelastic silicone, hoop rings, 55 kPa pumps) against
issue #14's targets: full inflation lifts the tip 50-70 mm, one chamber moves it >= 30 mm sideways away
from that chamber, the three 120 deg apart within 5 deg, and no element inverts.

"Full inflation" is the state the pumps settle at: every chamber at `full_inflation_pressure` (the pump
curve balancing the leak), solved as a static equilibrium under gravity (the 30 s run that gets there
gives the same tip to 0.1 mm: BENCHMARKS.md)."""

import numpy as np
import pytest

from softfd_sim.pneumatics import full_inflation_pressure, mass_flow
from softfd_sim.trunk import TrunkSimulator, prototype_plant

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

MATERIAL, PNEUMATICS = prototype_plant()
P_FULL = full_inflation_pressure(PNEUMATICS)


@pytest.fixture(scope='module')
def sim():
    return TrunkSimulator('default', material=MATERIAL, pneumatics=PNEUMATICS)


def tip_displacement(sim, gauge):
    x = sim.equilibrium(gauge)
    assert sim.elasticity.inverted == 0
    return x[sim.mesh.cap_top].mean(axis=0) - sim.x[sim.mesh.cap_top].mean(axis=0)


def test_full_inflation_pressure_is_where_the_pump_meets_the_leak():
    assert 0.9 * PNEUMATICS.stall_pressure < P_FULL < PNEUMATICS.stall_pressure
    flow = mass_flow(np.ones(3), np.full(3, P_FULL), PNEUMATICS)
    np.testing.assert_allclose(flow, 0.0, atol=1e-12 * PNEUMATICS.rho_atm * PNEUMATICS.free_flow)


def test_equilibrium_refuses_pressures_that_are_not_three_finite_numbers(sim):
    for bad in ([1e4, 1e4], [1e4, np.nan, 0.0]):
        with pytest.raises(ValueError, match='gauge must be 3 finite pressures'):
            sim.equilibrium(bad)


def test_equilibrium_continued_from_a_nearby_one_is_the_same_shape(sim):
    """From the equilibrium at 90 % of full inflation (a continuation: `start`) to the one reached from rest,
    within 1e-3 of the tip's 52 mm rise; a start of the wrong shape or with NaN refused."""
    top = sim.mesh.cap_top
    from_rest = sim.equilibrium(np.full(3, P_FULL))
    continued = sim.equilibrium(np.full(3, P_FULL), start=sim.equilibrium(np.full(3, 0.9 * P_FULL)))
    rise = from_rest[top, 2].mean() - sim.x[top, 2].mean()
    np.testing.assert_allclose(continued[top].mean(axis=0), from_rest[top].mean(axis=0), atol=1e-3 * rise)
    for bad in (from_rest[:-1], np.full_like(from_rest, np.nan)):
        with pytest.raises(ValueError, match='start must be finite node positions'):
            sim.equilibrium(np.full(3, P_FULL), start=bad)


def test_full_inflation_lifts_the_tip_by_50_to_70_mm(sim):
    d = tip_displacement(sim, np.full(3, P_FULL))
    assert 0.050 <= d[2] <= 0.070, f'{d[2] * 1e3:.1f} mm'
    assert np.hypot(d[0], d[1]) < 1e-6 * d[2]          # the mesh is 3-fold symmetric


def test_one_chamber_moves_the_tip_30_mm_away_and_the_three_are_120_degrees_apart(sim):
    d = np.array([tip_displacement(sim, P_FULL * np.eye(3)[i]) for i in range(3)])
    lateral = np.hypot(d[:, 0], d[:, 1])
    azimuth = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    assert np.all(lateral >= 0.030), lateral
    for i in range(3):
        away = (azimuth[i] - (120 * i + 180) + 180) % 360 - 180
        assert abs(away) < 5.0, f'chamber {i} moves the tip towards {azimuth[i]:.1f} deg'
    np.testing.assert_allclose(np.diff(azimuth) % 360, [120.0, 120.0], atol=0.01)     # 3-fold symmetric mesh


def test_filling_venting_and_random_inputs_invert_no_element():
    """A short version of the benchmark's 60 s (bench/prototype_plant.py): 2 s of full inflation, 1 s of
    vacuum, 2 s of one chamber against the others (the case that collapsed the others' walls under a
    stronger vacuum), then random commands held 0.2 s each."""
    sim = TrunkSimulator('default', material=MATERIAL, pneumatics=PNEUMATICS)
    rng = np.random.default_rng(1)
    schedule = [np.ones(3)] * 200 + [-np.ones(3)] * 100 + [np.array([1.0, -1.0, -1.0])] * 200
    schedule += [u for u in rng.uniform(-1, 1, size=(10, 3)) for _ in range(20)]
    worst, det_min = 0, np.inf
    for u in schedule:
        sim.step(u)
        worst, det_min = max(worst, sim.elasticity.inverted), min(det_min, sim.elasticity.J.min())
    assert worst == 0
    assert det_min > 0.3        # margin: the benchmark's 60 s reach 0.72, a collapsing wall falls through 0
