"""The ring springs (`softfd_sim.rings`): forces, energy and tangent against each other, tension only,
the line stiffness independent of the mesh, and the trunk's hoop edges."""

import numpy as np
import pytest

from softfd_sim.elasticity import Elasticity
from softfd_sim.materials import Yeoh
from softfd_sim.mesh import build_trunk_mesh, hoop_edges
from softfd_sim.rings import Rings


@pytest.fixture(scope='module')
def trunk():
    return build_trunk_mesh(resolution='default')


def ring_of(n, radius=0.01, k=1.0e3):
    """A closed n-gon of springs in the plane z = 0."""
    angle = 2 * np.pi * np.arange(n) / n
    rest = radius * np.column_stack([np.cos(angle), np.sin(angle), np.zeros(n)])
    return rest, Rings(rest, np.column_stack([np.arange(n), (np.arange(n) + 1) % n]), np.full(n, k))


def test_forces_are_minus_the_energy_gradient_and_the_tangent_their_derivative():
    rest, rings = ring_of(7)
    rng = np.random.default_rng(0)
    x = 1.2 * rest + 1e-3 * rng.normal(size=rest.shape)        # every spring taut
    f = np.zeros_like(x)
    rings.forces(x, f)
    h = 1e-8
    grad = np.array([(rings.energy(x + h * e.reshape(x.shape)) - rings.energy(x - h * e.reshape(x.shape))) / (2 * h)
                     for e in np.eye(x.size)]).reshape(x.shape)
    np.testing.assert_allclose(f, -grad, atol=1e-6 * np.abs(f).max())
    dx = rng.normal(size=x.shape)
    f_plus, f_minus = np.zeros_like(x), np.zeros_like(x)
    rings.forces(x + h * dx, f_plus)
    rings.forces(x - h * dx, f_minus)
    rings.forces(x, np.zeros_like(x))                          # the tangent at x again
    Kdx = np.zeros_like(x)
    rings.product(dx, Kdx)
    np.testing.assert_allclose(Kdx, -(f_plus - f_minus) / (2 * h), atol=1e-6 * np.abs(Kdx).max())
    np.testing.assert_allclose(rings.matrix() @ dx.ravel(), Kdx.ravel(), atol=1e-12 * np.abs(Kdx).max())


def test_a_slack_ring_carries_nothing_and_a_stretched_one_its_hoop_tension():
    rest, rings = ring_of(12, k=2.0e3)
    f = np.zeros_like(rest)
    assert rings.forces(0.9 * rest, f) == 0.0 and not f.any() and not rings.blocks.any()
    # stretched by 1.1: each spring's tension k (l - L) = 0.1 k L, and each node pulled towards the centre by
    # 2 T sin(pi / n) (Laplace)
    energy = rings.forces(1.1 * rest, f)
    L = rings.rest_length[0]
    assert energy == pytest.approx(12 * 0.5 * 2.0e3 * (0.1 * L) ** 2, rel=1e-12)
    radial = -np.einsum('ni,ni->n', f, rest) / np.linalg.norm(rest, axis=1)
    np.testing.assert_allclose(radial, 2 * 2.0e3 * 0.1 * L * np.sin(np.pi / 12), rtol=1e-12)


def test_line_stiffness_gives_the_same_tension_per_length_on_any_ring():
    """K w / L per edge: a ring stretched by lambda carries K w (lambda - 1) whatever its number of edges."""
    for n in (6, 12, 36):
        rest, _ = ring_of(n)
        edges = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
        rings = Rings.from_line_stiffness(rest, edges, np.full(n, 0.02), line_stiffness=6.0e3)
        f = np.zeros_like(rest)
        rings.forces(1.05 * rest, f)
        tension = rings.k * (1.05 - 1) * rings.rest_length
        np.testing.assert_allclose(tension, 6.0e3 * 0.02 * 0.05, rtol=1e-12)


def test_bad_rings_are_refused():
    rest, _ = ring_of(4)
    with pytest.raises(ValueError, match='one finite stiffness'):
        Rings(rest, [[0, 1], [1, 2]], [1.0])
    with pytest.raises(ValueError, match='node indices'):
        Rings(rest, [[0, 4]], [1.0])
    with pytest.raises(ValueError, match='zero rest length'):
        Rings(rest, [[1, 1]], [1.0])
    with pytest.raises(ValueError, match='line stiffness'):
        Rings.from_line_stiffness(rest, [[0, 1]], [0.01], -1.0)


def test_the_trunks_hoop_edges_ring_each_chamber_at_every_level(trunk):
    g = trunk.geometry
    edges, extent = hoop_edges(trunk, g.segment_centers(), g.chamber_radius)
    x = trunk.nodes
    assert np.allclose(x[edges[:, 0], 2], x[edges[:, 1], 2])
    levels = np.unique(x[edges[:, 0], 2])
    assert levels.min() == pytest.approx(g.end_wall) and levels.max() == pytest.approx(g.segment_length - g.end_wall)
    # each chamber: a closed ring per level (every node on two edges), the extents summing to its length
    for c in range(3):
        mine = np.linalg.norm(x[edges[:, 0], :2] - g.segment_centers()[c], axis=1) < 1.5 * g.chamber_radius
        counts = np.bincount(edges[mine].ravel(), minlength=trunk.n_nodes)
        assert set(np.unique(counts)) == {0, 2}
        per_level = len(edges[mine]) // len(levels)
        assert extent[mine].sum() == pytest.approx(per_level * (levels.max() - levels.min()), rel=1e-12)


def test_elasticity_with_rings_keeps_product_matrix_and_kept_state_consistent(trunk):
    g = trunk.geometry
    rings = Rings.from_line_stiffness(trunk.nodes, *hoop_edges(trunk, g.segment_centers(), g.chamber_radius), 6.0e3)
    model = Elasticity(trunk.nodes, trunk.tets, Yeoh.neo_hookean(3.4e4, 0.45), rings=rings)
    rng = np.random.default_rng(1)
    center = np.r_[g.segment_centers()[0], 0.0]
    bulge = trunk.nodes + 0.15 * (trunk.nodes - center) * [1, 1, 0] + 1e-4 * rng.normal(size=trunk.nodes.shape)
    model.forces(bulge)
    assert rings.blocks.any()                                   # chamber 0's rings are taut
    kept = model.tangent_state()
    dx = rng.normal(size=trunk.nodes.shape)
    Kdx = model.stiffness_product(dx)
    np.testing.assert_allclose(model.stiffness_matrix(kept) @ dx.ravel(), Kdx.ravel(), atol=1e-9 * np.abs(Kdx).max())
    model.forces(trunk.nodes)                                   # another state; the kept one still applies
    np.testing.assert_allclose(model.stiffness_product(dx, kept), Kdx, atol=1e-12 * np.abs(Kdx).max())
    assert model.energy(trunk.nodes) == pytest.approx(0.0, abs=1e-12) and model.energy(bulge) > 1e-3
