"""Chamber air model: pump curves, leak, blocking, the ideal gas and the pressure load."""

import numpy as np
import pytest

from softfd_sim.pneumatics import (R_AIR, ChamberSurfaces, PneumaticParams, ambient_mass,
                                   gauge_pressure, mass_flow)

P = PneumaticParams()
FREE = P.rho_atm * P.free_flow          # kg/s, a pump's free mass flow


def test_inflate_pump_curve_is_linear_from_free_flow_to_stall():
    no_leak = PneumaticParams(leak_conductance=0.0)
    gauge = np.array([0.0, 0.5 * P.stall_pressure, P.stall_pressure])
    flow = mass_flow([1.0, 1.0, 1.0], gauge, no_leak)
    np.testing.assert_allclose(flow, [FREE, FREE / 2, 0.0], rtol=1e-12, atol=1e-18)
    # duty scales the flow
    np.testing.assert_allclose(mass_flow([0.5, 0, 0], np.zeros(3), no_leak)[0], FREE / 2, rtol=1e-12)


def test_deflate_pump_stops_at_its_vacuum_limit():
    no_leak = PneumaticParams(leak_conductance=0.0)
    gauge = np.array([0.0, P.vacuum_pressure, 10 * abs(P.vacuum_pressure)])
    flow = mass_flow([-1.0, -1.0, -1.0], gauge, no_leak)
    np.testing.assert_allclose(flow, [-FREE, 0.0, -2 * FREE], rtol=1e-12, atol=1e-18)


def test_hold_leaks_towards_ambient_only():
    gauge = np.array([5e4, 0.0, -2e4])
    flow = mass_flow([0.0, 0.0, 0.0], gauge, P)
    np.testing.assert_allclose(flow, -P.rho_atm * P.leak_conductance * gauge, rtol=1e-12)
    assert flow[0] < 0 < flow[2] and flow[1] == 0


def test_supply_overvoltage_scales_flow_and_stall_pressure():
    no_leak = PneumaticParams(leak_conductance=0.0)
    nominal_stall = np.full(3, P.stall_pressure)
    assert mass_flow([1, 1, 1], nominal_stall, no_leak)[0] == 0.0
    boosted = mass_flow([1, 1, 1], nominal_stall, no_leak, supply=1.5)
    # at the nominal stall pressure a 1.5x pump still delivers 1.5 * (1 - 1/1.5) = 0.5 of free flow
    np.testing.assert_allclose(boosted, 0.5 * FREE, rtol=1e-12)
    np.testing.assert_allclose(mass_flow([1, 0, 0], np.zeros(3), no_leak, supply=1.5)[0], 1.5 * FREE)


def test_blocked_tube_exchanges_no_air():
    gauge = np.array([3e4, 3e4, 3e4])
    flow = mass_flow([1.0, -1.0, 0.0], gauge, P, blocked=np.array([1.0, 1.0, 0.5]))
    assert flow[0] == 0.0 and flow[1] == 0.0
    np.testing.assert_allclose(flow[2], 0.5 * mass_flow([0, 0, 0], gauge, P)[2])


def test_commands_beyond_one_are_clipped():
    np.testing.assert_array_equal(mass_flow([3.0, -7.0, 0], np.zeros(3), P),
                                  mass_flow([1.0, -1.0, 0], np.zeros(3), P))


def test_mismatched_commands_pressures_or_blockages_are_refused():
    with pytest.raises(ValueError, match=r'one length, got shapes \(2,\), \(3,\), \(3,\)'):
        mass_flow([1.0, 1.0], np.zeros(3), P)
    with pytest.raises(ValueError, match=r'one length, got shapes \(3,\), \(3,\), \(2,\)'):
        mass_flow(np.ones(3), np.zeros(3), P, blocked=np.zeros(2))


def test_isothermal_ideal_gas():
    volume = np.full(3, 3e-5)
    mass = ambient_mass(volume, P)
    np.testing.assert_allclose(gauge_pressure(mass, volume, P), 0.0, atol=1e-9)
    # twice the air in the same volume: twice the absolute pressure
    np.testing.assert_allclose(gauge_pressure(2 * mass, volume, P), P.p_atm, rtol=1e-12)
    np.testing.assert_allclose(P.rho_atm, P.p_atm / (R_AIR * P.temperature))


def test_invalid_parameters_are_rejected():
    with pytest.raises(ValueError, match='invalid pneumatic'):
        PneumaticParams(vacuum_pressure=1e4)
    with pytest.raises(ValueError, match='invalid pneumatic'):
        PneumaticParams(free_flow=0.0)


def box_surface(lo, hi):
    """Closed surface of an axis-aligned box, 12 triangles with normals pointing inside."""
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    tris = []
    for a, b, c, d in quads:
        tris += [(a, b, c), (a, c, d)]
    tris = np.array(tris)
    center = corners.mean(axis=0)
    for t in tris:   # orient inward
        p = corners[t]
        if np.cross(p[1] - p[0], p[2] - p[0]) @ (center - p.mean(axis=0)) < 0:
            t[[1, 2]] = t[[2, 1]]
    return corners, tris


def test_chamber_volume_and_closed_surface_pressure_balance():
    corners, tris = box_surface((0, 0, 0), (0.01, 0.02, 0.03))
    surfaces = ChamberSurfaces([tris, tris, tris], len(corners))
    np.testing.assert_allclose(surfaces.volumes(corners), 6e-6, rtol=1e-12)
    f = surfaces.forces(corners, np.array([1e4, 0.0, 0.0]))
    # a uniform pressure on a closed surface has no resultant
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-12)
    # ... and pushes the walls outwards: the top face (z = 0.03, area 2e-4 m^2) gets +z force p * A
    top = corners[:, 2] == 0.03
    np.testing.assert_allclose(f[top, 2].sum(), 1e4 * 2e-4, rtol=1e-12)


def test_volume_gradients_are_exact_and_give_the_pressure_force():
    """dV_i/dx of a closed triangulated surface: the volume's change under a small displacement to second
    order, zero for another chamber, and sum_i p_i dV_i/dx is the pressure load."""
    corners, tris = box_surface((0, 0, 0), (0.01, 0.02, 0.03))
    n = len(corners)
    surfaces = ChamberSurfaces([tris, tris + n], 2 * n)
    x = np.vstack([corners, corners + [0.05, 0.0, 0.0]])
    direction = np.random.default_rng(3).standard_normal(x.shape)
    volume, area = surfaces.volumes_and_areas(x)
    G = surfaces.volume_gradients(area)
    assert G.shape == (2, 2 * n, 3) and np.all(G[0, n:] == 0)
    errors = []
    for eps in (1e-5, 1e-6):                   # the first-order change's error falls as eps^2 (exact gradient)
        change = surfaces.volumes(x + eps * direction) - volume
        errors.append(np.abs(np.einsum('cnd,nd->c', G, eps * direction) - change).max() / np.abs(change).max())
    assert errors[1] < 1e-4 and errors[1] == pytest.approx(0.1 * errors[0], rel=0.05)    # relative: as eps
    p = np.array([3e4, -2e3])
    np.testing.assert_allclose(np.einsum('c,cnd->nd', p, G), surfaces.forces_from_areas(area, p), rtol=1e-12,
                               atol=1e-15)
