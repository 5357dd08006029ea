"""The chambers' air from the commands: the pump law at rest volume, what it remembers, its files."""

import numpy as np
import pytest

from softfd_identify.air_estimate import AirEstimate, default_air_path
from softfd_identify.coverage import TAUS, history, lags
from softfd_sim.pneumatics import R_AIR, PneumaticParams, full_inflation_pressure, mass_flow

SHIPPED_AIR = AirEstimate.from_yaml(default_air_path())


@pytest.mark.slow
def test_the_shipped_air_is_the_demo_plants_pumps_and_chambers_at_rest_and_fully_inflated():
    from softfd_sim.sim_driver import SHIPPED, simulator
    sim = simulator(SHIPPED)
    assert SHIPPED_AIR.params == sim.pneumatics
    np.testing.assert_allclose(SHIPPED_AIR.volume, sim.chamber_volume(), rtol=1e-3)
    for _ in range(10000):                                  # 100 s at full duty: settled (5 s time constant)
        sim.step(np.ones(3))
    p = sim.gauge_pressure()
    np.testing.assert_allclose(p, full_inflation_pressure(sim.pneumatics), rtol=1e-4)
    np.testing.assert_allclose(SHIPPED_AIR.chamber_volume(p), sim.chamber_volume(), rtol=2e-3)


def test_the_estimate_keeps_the_air_mass_the_pump_law_moves():
    air, dt = SHIPPED_AIR, 0.01
    U = np.concatenate([np.ones((1000, 3)), np.full((1000, 3), -0.3), np.full((1000, 3), 0.4)])
    U[:, 1] *= 0.5
    P = air.run(U, dt)
    mass = (P + air.params.p_atm) * air.chamber_volume(P) / (R_AIR * air.params.temperature)    # (k, 3), kg
    moved = np.cumsum([mass_flow(u, p, air.params) * dt for u, p in zip(U[:-1], P[:-1])], axis=0)
    # the mass it holds is the mass the law moved (forward Euler on the mass, the pressure its exact root)
    np.testing.assert_allclose(mass[1:] - mass[0], moved, rtol=1e-9, atol=1e-12 * mass.max())
    np.testing.assert_allclose(air.pressure(air.mass(P[1500])), P[1500], atol=1e-6)
    assert P[1000, 0] > 0.9 * full_inflation_pressure(air.params) * (1 - np.exp(-1.0))   # filled in ~5 s


def test_a_held_command_settles_where_the_pump_flow_equals_the_leak():
    air = SHIPPED_AIR
    P = air.run(np.ones((20000, 3)), 0.01)                  # 200 s at full duty: many fill time constants
    assert np.all(P[0] == 0.0)                              # from ambient
    np.testing.assert_allclose(P[-1], full_inflation_pressure(air.params), rtol=1e-6)
    # deflating: the vacuum pump's flow -|u| Q (1 + p / |p_vac|) against the leak G p
    u, a = 0.5, air.params
    expected = -u * a.free_flow / (u * a.free_flow / -a.vacuum_pressure + a.leak_conductance)
    np.testing.assert_allclose(air.run(np.full((20000, 3), -u), 0.01)[-1], expected, rtol=1e-6)


def test_air_held_by_closed_valves_leaks_at_the_leak_rate_while_the_lags_forget():
    stiff = AirEstimate(SHIPPED_AIR.params, SHIPPED_AIR.volume, (0.0,) * 3)      # rigid chambers: a closed form
    dt = 0.01
    U = np.concatenate([np.full((3000, 3), 0.5), np.zeros((1500, 3))])    # inflate 30 s, then valves closed 15 s
    P = stiff.run(U, dt)
    # with the valves closed the air leaves through the leak alone, dm/dt = -rho_atm G p: in a rigid chamber
    # dp/dt = -(R T rho_atm G / V) p = -(p_atm G / V) p, a decay at that rate (1499 Euler steps of 10 ms)
    rate = stiff.params.p_atm * stiff.params.leak_conductance / stiff.volume[0]
    p0 = P[3000, 0]
    assert P[-1, 0] == pytest.approx(p0 * np.exp(-rate * 14.99), rel=1e-3)
    # a compliant chamber holds more air at the same pressure: it drains slower
    compliant = SHIPPED_AIR.run(U, dt)
    assert compliant[-1, 0] / compliant[3000, 0] > P[-1, 0] / p0 > 0.4
    # the lags have forgotten the inflation (the 3 s lag at 0.7 %), the history has not: a hold of u = 0 from
    # rest is within 0.01 in the lags alone, far more with the air
    L = lags(U, dt, TAUS)
    rest = history(np.zeros((len(TAUS), 3)), np.zeros(3), TAUS, SHIPPED_AIR, 0.0)
    assert np.linalg.norm(L[-1]) < 0.01
    assert np.linalg.norm(history(L[-1], compliant[-1], TAUS, SHIPPED_AIR, 0.0) - rest) > 0.5


def test_an_air_estimate_round_trips_through_its_array_and_refuses_bad_parameters(tmp_path):
    assert AirEstimate.from_arrays(SHIPPED_AIR.arrays()) == SHIPPED_AIR
    with pytest.raises(ValueError, match='volumes'):
        AirEstimate(PneumaticParams(), (3e-5, -1.0, 3e-5), (0.0,) * 3)
    with pytest.raises(ValueError, match='one compliance'):
        AirEstimate(PneumaticParams(), (3e-5,) * 3, (0.0,) * 2)
    with pytest.raises(ValueError, match='at least its rest volume'):
        AirEstimate.from_volumes(PneumaticParams(), [3e-5], [2e-5])
    with pytest.raises(ValueError, match='parameters, the volumes and the compliances'):
        AirEstimate.from_arrays(np.ones(4))
    bad = tmp_path / 'air.yaml'
    for text, message in (('rest_volume: 3e-5\n  full_volume: 6e-5\n  flow: 1.0', 'unknown key'),
                          ('free_flow: 3e-5\n  rest_volume: 3e-5', 'full_volume'),
                          ('rest_volume: 3e-5\n  full_volume: 6e-5\n  stall_pressure: -1.0',
                           'invalid pneumatic parameters')):
        bad.write_text(f'air:\n  {text}\n')
        with pytest.raises(ValueError, match=message):
            AirEstimate.from_yaml(bad)
    bad.write_text('air:\n  rest_volume: [3e-5, 3e-5]\n  full_volume: 6e-5\n  chambers: 2\n')
    two = AirEstimate.from_yaml(bad)
    assert two.m == 2 and two.chamber_volume([full_inflation_pressure(two.params)] * 2) == pytest.approx([6e-5] * 2)
