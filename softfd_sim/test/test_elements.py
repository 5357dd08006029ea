"""Integration cells of linear and quadratic tetrahedra (`softfd_sim.elements`) and the quadratic mesh
(`softfd_sim.mesh.quadratic_mesh`): exactness of the rules, the patch test, the lumped masses, the curved walls."""

import numpy as np
import pytest

from softfd_sim.elasticity import Elasticity
from softfd_sim.elements import element_volumes, integration_cells, lumped_masses
from softfd_sim.materials import Yeoh
from softfd_sim.mesh import bar_mesh, build_trunk_mesh, hoop_edges, quadratic_mesh, tet_volumes
from softfd_sim.pneumatics import ChamberSurfaces


@pytest.fixture(scope='module')
def bars():
    linear = bar_mesh(0.01, 0.03, 2, 3)
    return linear, quadratic_mesh(linear)


def test_the_cells_integrate_volume_and_reproduce_polynomials_of_their_order(bars):
    """Weights sum to each element's volume; grad N sums to zero; F of x = A X + b is A at every cell of both
    orders, and the quadratic cells reproduce a quadratic field's gradient exactly."""
    rng = np.random.default_rng(3)
    A, b = np.eye(3) + 0.3 * rng.normal(size=(3, 3)), rng.normal(size=3)
    for mesh in bars:
        cells, grads, weights, owner = integration_cells(mesh.nodes, mesh.tets)
        np.testing.assert_allclose(np.bincount(owner, weights), tet_volumes(mesh.nodes, mesh.tets), rtol=1e-12)
        np.testing.assert_allclose(grads.sum(axis=1), 0.0, atol=1e-9)
        F = np.einsum('dai,daj->dij', (mesh.nodes @ A.T + b)[cells], grads)
        np.testing.assert_allclose(F, np.broadcast_to(A, F.shape), atol=1e-12)
    quadratic = bars[1]
    cells, grads, _, _ = integration_cells(quadratic.nodes, quadratic.tets)
    X = quadratic.nodes
    field = np.column_stack([X[:, 0] + 40 * X[:, 2] ** 2, X[:, 1] + 30 * X[:, 0] * X[:, 1], X[:, 2]])
    F = np.einsum('dai,daj->dij', field[cells], grads)
    point = _gauss_points(X, quadratic.tets)              # where each cell's F is evaluated
    exact = np.zeros_like(F)
    exact[:, 0, 0], exact[:, 0, 2] = 1.0, 80 * point[:, 2]
    exact[:, 1, 0], exact[:, 1, 1] = 30 * point[:, 1], 1.0 + 30 * point[:, 0]
    exact[:, 2, 2] = 1.0
    np.testing.assert_allclose(F, exact, atol=1e-10)


def _gauss_points(X, t10):
    """Positions (4E, 3) of the quadratic tetrahedra's Gauss points, in `integration_cells` order."""
    a, b = (5 + 3 * np.sqrt(5)) / 20, (5 - np.sqrt(5)) / 20
    corners, middles = X[t10[:, :4]], X[t10[:, 4:]]
    edges = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]
    out = []
    for g in range(4):
        L = np.full(4, b)
        L[g] = a
        N_corner = L * (2 * L - 1)
        N_middle = np.array([4 * L[i] * L[j] for i, j in edges])
        out.append(np.einsum('a,eai->ei', N_corner, corners) + np.einsum('a,eai->ei', N_middle, middles))
    return np.concatenate(out)


def test_an_affinely_deformed_quadratic_mesh_is_in_equilibrium_inside(bars):
    """The patch test: under x = A X + b every interior node of the quadratic bar carries zero elastic force
    (the uniform stress's divergence), the boundary nodes balance, and the energy is V W(A)."""
    quadratic = bars[1]
    material = Yeoh.neo_hookean(6e4, 0.45)
    model = Elasticity(quadratic.nodes, quadratic.tets, material)
    A = np.array([[1.2, 0.1, 0.0], [0.0, 0.9, 0.05], [0.02, 0.0, 1.1]])
    x = quadratic.nodes @ A.T + np.array([0.01, -0.02, 0.005])
    f = model.forces(x)
    X = quadratic.nodes
    lo, hi = X.min(axis=0), X.max(axis=0)
    interior = np.all((X > lo + 1e-9) & (X < hi - 1e-9), axis=1)
    assert interior.sum() > 0
    scale = np.abs(f).max()
    np.testing.assert_allclose(f[interior], 0.0, atol=1e-9 * scale)
    np.testing.assert_allclose(f.sum(axis=0), 0.0, atol=1e-9 * scale)
    volume = element_volumes(X, quadratic.tets).sum()
    assert model.last_energy == pytest.approx(volume * float(material.energy_density(A)), rel=1e-10)


def test_lumped_masses_sum_to_the_mass_with_positive_corners(bars):
    """Total mass rho V for both orders; HRZ gives the quadratic element's corners 1/36 of it, each middle
    node 4/27 (the row sums would make the corners negative)."""
    linear, quadratic = bars
    rho = 1070.0
    volume = tet_volumes(linear.nodes, linear.tets).sum()
    for mesh in bars:
        assert lumped_masses(mesh.nodes, mesh.tets, rho).sum() == pytest.approx(rho * volume, rel=1e-12)
    one = quadratic.tets[:1]
    m = lumped_masses(quadratic.nodes, one, rho)[one[0]]
    element = rho * tet_volumes(quadratic.nodes, one)[0]
    np.testing.assert_allclose(m[:4], element / 36, rtol=1e-12)
    np.testing.assert_allclose(m[4:], element * 4 / 27, rtol=1e-12)


def test_the_quadratic_trunk_follows_its_curved_walls():
    """build_trunk_mesh(order=2): middle nodes of the chamber walls on the chamber cylinder; the chamber
    (its faces split in four) is the 2n-gon's prism, not the n-gon's: volume 0.9886 of the cylinder
    against 0.955 for the linear mesh; rings at the middle levels too (twice the extent in all, half
    the edges' lengths); the base's and the top's middle nodes fixed and in the cap; no element inverted."""
    linear = build_trunk_mesh(resolution='default')
    quadratic = build_trunk_mesh(resolution='default', order=2)
    g = quadratic.geometry
    assert quadratic.order == 2 and quadratic.tets.shape == (linear.n_tets, 10)
    chamber_length = g.segment_length - 2 * g.end_wall
    cylinder = np.pi * g.chamber_radius ** 2 * chamber_length
    ratios = [ChamberSurfaces(m.chamber_faces, m.n_nodes).volumes(m.nodes) / cylinder for m in (linear, quadratic)]
    rim = linear.nodes[np.unique(linear.chamber_faces[0]), :2] - g.segment_centers()[0]
    rim = rim[np.isclose(np.linalg.norm(rim, axis=1), g.chamber_radius)]
    n_rim = len(np.unique(np.round(np.arctan2(rim[:, 1], rim[:, 0]), 9)))              # nodes around a chamber
    polygon = lambda n: n / (2 * np.pi) * np.sin(2 * np.pi / n)                         # noqa: E731
    assert ratios[0] == pytest.approx(np.full(3, polygon(n_rim)), rel=2e-3)
    assert ratios[1] == pytest.approx(np.full(3, polygon(2 * n_rim)), rel=2e-3)
    (edges_1, extent_1), (edges_2, extent_2) = (hoop_edges(m, g.segment_centers(), g.chamber_radius)
                                                for m in (linear, quadratic))
    assert extent_2.sum() == pytest.approx(2 * extent_1.sum(), rel=1e-9)               # every ring edge halved
    assert len(np.unique(quadratic.nodes[edges_2, 2])) == 2 * len(np.unique(linear.nodes[edges_1, 2])) - 1
    middle = quadratic.nodes[np.unique(np.concatenate(quadratic.chamber_faces))]
    radial = np.min(np.linalg.norm(middle[:, None, :2] - g.segment_centers()[None], axis=2), axis=1)
    on_wall = np.abs(radial - g.chamber_radius) < 1e-3
    np.testing.assert_allclose(radial[on_wall], g.chamber_radius, atol=1e-12)
    assert quadratic.fixed.sum() > linear.fixed.sum() and len(quadratic.cap_top) > len(linear.cap_top)
    assert np.all(element_volumes(quadratic.nodes, quadratic.tets) > 0)
    with pytest.raises(ValueError, match='element order must be 1'):
        build_trunk_mesh(resolution='default', order=3)
    with pytest.raises(ValueError, match='needs a linear mesh'):
        quadratic_mesh(quadratic)


def test_use_cells_evaluates_at_the_cells_given(bars):
    """Another rule through `Elasticity.use_cells`: every linear cell twice at half its weight gives the same
    forces and energy, with the cell arrays (and a fresh tangent state) of the new rule."""
    linear = bars[0]
    material = Yeoh.neo_hookean(6e4, 0.45)
    model = Elasticity(linear.nodes, linear.tets, material)
    x = linear.nodes + 0.1 * linear.nodes[:, [2, 0, 1]] ** 2
    f, energy = model.forces(x), model.last_energy
    cells, grads, weights, owner = integration_cells(linear.nodes, linear.tets)
    model.use_cells(np.tile(cells, (2, 1)), np.tile(grads, (2, 1, 1)), np.tile(weights / 2, 2), np.zeros(2 * len(owner)))
    assert model.state.shape[0] == model.R.shape[0] == 2 * linear.n_tets
    np.testing.assert_allclose(model.forces(x), f, rtol=1e-12, atol=1e-12 * np.abs(f).max())
    assert model.last_energy == pytest.approx(energy, rel=1e-12)
