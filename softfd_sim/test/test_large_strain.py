"""Large strain on the mesh: a hyperelastic bar stretched to 1.5 against the law's uniaxial closed form,
and the backward-Euler Newton iterations' stopping rule."""

import numpy as np
import pytest

from softfd_sim.elasticity import Elasticity
from softfd_sim.implicit_euler import ImplicitEuler, static_equilibrium
from softfd_sim.materials import Yeoh, bulk_modulus
from softfd_sim.elements import lumped_masses
from softfd_sim.mesh import bar_mesh
from uniaxial_stretch import uniaxial

C = (17.0e3, -0.2e3, 0.023e3)                     # Ecoflex 00-30 (Steck et al.), Pa
LAW = Yeoh(c1=C[0], c2=C[1], c3=C[2], bulk=bulk_modulus(2 * C[0], 0.45))


def traction_load(m, traction):
    """Nodal forces (N, 3) of a uniform dead traction (3,), Pa, on the top face: each top triangle's
    rest area times the traction, a third to each of its nodes (exact for linear elements)."""
    on_top = np.isin(m.tets, m.cap_top)
    load = np.zeros_like(m.nodes)
    for tet, flags in zip(m.tets, on_top):
        if flags.sum() == 3:
            a, b, c = m.nodes[tet[flags]]
            area = 0.5 * np.linalg.norm(np.cross(b - a, c - a))
            load[tet[flags]] += area * traction / 3
    return load


def bar(law, width=0.01, length=0.1, n=3, n_length=30):
    m = bar_mesh(width, length, n, n_length)
    mass = lumped_masses(m.nodes, m.tets, 1070.0)
    return m, mass, Elasticity(m.nodes, m.tets, law)


def test_bar_pulled_to_stretch_1_5_follows_the_uniaxial_law_within_2_percent():
    """A dead load P A_0 on the free end of a clamped Ecoflex bar (10 x 10 x 100 mm): in its middle third,
    far from the clamp, the stretch is uniaxial; the nominal stress the law gives at the measured stretch
    matches the applied one within 2 % (the clamp's end effect is the error)."""
    width, length = 0.01, 0.1
    P = uniaxial(LAW, 1.5, axis=2)[0]
    m, mass, model = bar(LAW, width, length)
    load = traction_load(m, P * np.array([0.0, 0.0, 1.0]))
    x, steps = static_equilibrium(mass, model, m.fixed, lambda _x: load, m.nodes.copy(), tol=1e-9, max_steps=200)
    z0 = m.nodes[:, 2]
    lo, hi = np.isclose(z0, length / 3), np.isclose(z0, 2 * length / 3)
    stretch = (x[hi, 2].mean() - x[lo, 2].mean()) / (length / 3)
    assert stretch == pytest.approx(1.5, rel=0.05)
    assert uniaxial(LAW, stretch, axis=2)[0] == pytest.approx(P, rel=0.02)
    assert model.inverted == 0


def test_newton_iterations_bring_the_step_residual_below_the_tolerance():
    """A bar released from 40 % stretch (a violent first step: the bar's axial mode has omega h ~ 1.5): the
    linearised step alone leaves a residual above the default criterion (3e-2 of the force impulse, where
    Newton starts) and above 1e-3; with Newton iterations every step ends below the tolerance it was given,
    and the motion approaches that of a tight solve."""
    m, mass, model = bar(LAW, n_length=10)
    stretched = m.nodes * [1, 1, 1.4]
    results = {}
    for name, max_newton, tol in (('linear', 0, None), ('default', 8, None), ('newton', 8, 1e-3),
                                  ('tight', 30, 1e-9)):
        model = Elasticity(m.nodes, m.tets, LAW)
        solver = ImplicitEuler(mass, model, m.fixed, dt=0.01, rayleigh_mass=0.1, rayleigh_stiffness=0.01,
                               tol=1e-10, max_newton=max_newton, **({} if tol is None else {'newton_tol': tol}))
        x, v, residuals = stretched.copy(), np.zeros_like(stretched), []
        for _ in range(5):
            x, v = solver.step(x, v, lambda _x: np.zeros_like(_x))
            residuals.append(solver.stats.newton_residual)
        results[name] = (x, np.array(residuals), solver.stats, solver.newton_tol)
    assert results['default'][3] == 3e-2
    assert results['linear'][1].max() > 3e-2
    for name in ('default', 'newton'):
        _, residuals, stats, tol = results[name]
        assert residuals.max() <= tol and stats.total_newton > 0 and stats.newton_not_converged == 0
    tight = results['tight'][0]
    err = {k: np.abs(results[k][0] - tight).max() for k in ('linear', 'default', 'newton')}
    assert err['newton'] < err['default'] < err['linear']
    assert err['newton'] < 0.2 * err['linear']


def test_newton_parameters_are_validated():
    m, mass, model = bar(LAW, n_length=2)
    with pytest.raises(ValueError, match='newton_tol'):
        ImplicitEuler(mass, model, m.fixed, dt=0.01, newton_tol=0.0)
