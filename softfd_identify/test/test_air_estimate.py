"""The chambers' air from the commands: the pump law at rest volume, what it remembers, its files."""

import numpy as np
import pytest

from softfd_identify.air_estimate import AirEstimate, default_air_path
from softfd_identify.coverage import TAUS, history, lags
from softfd_sim.pneumatics import R_AIR, PneumaticParams, full_inflation_pressure

SHIPPED_AIR = AirEstimate.from_yaml(default_air_path())


def test_the_shipped_air_is_the_demo_plants_pumps_and_rest_volume():
    from softfd_sim.sim_driver import SHIPPED, simulator
    sim = simulator(SHIPPED)
    assert SHIPPED_AIR.params == sim.pneumatics
    np.testing.assert_allclose(SHIPPED_AIR.volume, sim.chamber_volume(), rtol=1e-4)


def test_a_held_command_settles_where_the_pump_flow_equals_the_leak():
    air = SHIPPED_AIR
    for level in (1.0, 0.3, -0.5, 0.0):
        u = np.full(3, level)
        p = np.zeros(3)
        for _ in range(20000):                       # 200 s: many fill time constants, and the leak's
            p = air.step(p, u, 0.01)
        np.testing.assert_allclose(air.held(u), p, rtol=1e-6, atol=1e-3)
    assert air.held(np.ones(3))[0] == pytest.approx(full_inflation_pressure(air.params), rel=1e-12)
    assert np.all(air.held(np.zeros(3)) == 0.0)


def test_air_held_by_closed_valves_leaks_at_the_leak_rate_while_the_lags_forget():
    air, dt = SHIPPED_AIR, 0.01
    U = np.concatenate([np.full((3000, 3), 0.5), np.zeros((1500, 3))])    # inflate 30 s, then valves closed 15 s
    P = air.run(U, dt)
    # with the valves closed the air leaves through the leak alone, dm/dt = -rho_atm G p: at the rest volume
    # dp/dt = -(R T rho_atm G / V) p = -(p_atm G / V) p, a decay at that rate (1499 Euler steps of 10 ms)
    rate = air.params.p_atm * air.params.leak_conductance / air.volume[0]
    p0 = P[3000, 0]
    assert P[-1, 0] == pytest.approx(p0 * np.exp(-rate * 14.99), rel=1e-3)
    assert P[-1, 0] > 0.4 * p0 > 0.4 * 0.8 * air.held(np.full(3, 0.5))[0]
    # the lags have forgotten the inflation (the 3 s lag at 0.7 %), the history has not: a hold of u = 0 from
    # rest is 0.1 away in the lags alone, far more with the air
    L = lags(U, dt, TAUS)
    rest = history(np.zeros((len(TAUS), 3)), np.zeros(3), air)
    assert np.linalg.norm(L[-1]) < 0.01
    assert np.linalg.norm(history(L[-1], P[-1], air) - rest) > 0.5


def test_an_air_estimate_round_trips_through_its_array_and_refuses_bad_parameters(tmp_path):
    back = AirEstimate.from_arrays(SHIPPED_AIR.arrays())
    assert back == SHIPPED_AIR
    with pytest.raises(ValueError, match='volumes'):
        AirEstimate(PneumaticParams(), (3e-5, -1.0, 3e-5))
    with pytest.raises(ValueError, match='parameters and the volumes'):
        AirEstimate.from_arrays(np.ones(4))
    bad = tmp_path / 'air.yaml'
    bad.write_text('air:\n  chamber_volume: 3e-5\n  flow: 1.0\n')
    with pytest.raises(ValueError, match='unknown key'):
        AirEstimate.from_yaml(bad)
    bad.write_text('air:\n  free_flow: 3e-5\n')
    with pytest.raises(ValueError, match='chamber_volume'):
        AirEstimate.from_yaml(bad)
    bad.write_text('air:\n  chamber_volume: 3e-5\n  stall_pressure: -1.0\n')
    with pytest.raises(ValueError, match='invalid pneumatic parameters'):
        AirEstimate.from_yaml(bad)
    assert AirEstimate.from_yaml(default_air_path()).m == 3
