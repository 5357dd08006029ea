"""The FEM of any material against exact results: patch test, rigid motions, energy, stiffness, beam theory."""

import numpy as np
import pytest

from softfd_sim.elasticity import Elasticity, polar_rotation
from softfd_sim.implicit_euler import static_equilibrium
from softfd_sim.materials import CorotationalLinear, Yeoh
from softfd_sim.elements import lumped_masses
from softfd_sim.mesh import bar_mesh, build_trunk_mesh

E, NU = 5e5, 0.4


@pytest.fixture(scope='module')
def trunk():
    return build_trunk_mesh(resolution='default')


MU = E / (2 * (1 + NU))
LAWS = {'corotational': CorotationalLinear(young=E, poisson=NU), 'neo-hookean': Yeoh.neo_hookean(MU, NU),
        'yeoh+fibres': Yeoh(c1=MU / 2, c2=0.05 * MU, c3=0.001 * MU, bulk=Yeoh.neo_hookean(MU, NU).bulk,
                            fibre_modulus=20 * E)}


def hoop(trunk):
    """A fibre direction per element: the hoop direction about the trunk axis at its centroid."""
    c = trunk.nodes[trunk.tets].mean(axis=1)
    a = np.column_stack([-c[:, 1], c[:, 0], np.zeros(len(c))])
    return a / np.linalg.norm(a, axis=1, keepdims=True)


@pytest.fixture(params=list(LAWS))
def model(trunk, request):
    """Each law; the fibres along one direction everywhere (a uniform material, for the patch test)."""
    fibre = np.tile([0.6, 0.8, 0.0], (trunk.n_tets, 1)) if LAWS[request.param].fibre_modulus else None
    return Elasticity(trunk.nodes, trunk.tets, LAWS[request.param], fibre=fibre)


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def force_scale(model, strain=1e-3):
    """Typical nodal force magnitude at a strain of 1e-3, N: E * strain * element area."""
    return E * strain * np.mean(model.volume) ** (2 / 3)


def boundary_nodes(tets):
    faces = np.sort(np.concatenate([tets[:, [0, 1, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 3]],
                                    tets[:, [1, 2, 3]]]), axis=1)
    unique, counts = np.unique(faces, axis=0, return_counts=True)
    return np.unique(unique[counts == 1])


def test_patch_test_affine_field_gives_exact_constant_gradient_and_interior_equilibrium(model, trunk):
    eps = np.array([[2e-3, 5e-4, -1e-4], [5e-4, -1e-3, 3e-4], [-1e-4, 3e-4, 1.5e-3]])
    x = trunk.nodes @ (np.eye(3) + eps).T + np.array([0.01, -0.02, 0.005])
    np.testing.assert_allclose(model.deformation_gradient(x), np.broadcast_to(np.eye(3) + eps, (trunk.n_tets, 3, 3)),
                               atol=1e-12)
    f = model.forces(x)
    interior = np.setdiff1d(np.arange(trunk.n_nodes), boundary_nodes(trunk.tets))
    assert len(interior) > 50
    # constant stress: every interior node is in equilibrium (only boundary nodes carry traction)
    assert np.abs(f[interior]).max() < 1e-9 * force_scale(model)
    assert np.abs(f).max() > 0.1 * force_scale(model)


def test_rotated_affine_field_gives_the_rotated_forces(model, trunk):
    """Objectivity on the mesh: f(R x) = R f(x), the same energy."""
    eps = np.diag([1e-2, -2e-2, 5e-3])
    R = rotation([1, 2, 3], 0.9)
    x = trunk.nodes @ (np.eye(3) + eps).T
    f, energy = model.forces(x), model.last_energy
    np.testing.assert_allclose(model.forces(x @ R.T), f @ R.T, atol=1e-9 * np.abs(f).max())
    assert model.last_energy == pytest.approx(energy, rel=1e-9)
    assert model.energy(x @ R.T) == pytest.approx(energy, rel=1e-9)


@pytest.mark.parametrize('angle', [0.0, 0.3, 1.7, np.pi - 0.01])
def test_rigid_motions_give_zero_elastic_force(model, trunk, angle):
    x = trunk.nodes @ rotation([0.2, -1, 0.4], angle).T + np.array([0.3, -0.1, 0.05])
    # round-off only: coordinates of 0.3 m carry ~1e-16 relative error, a strain of order
    # 1e-16 * 0.3 m / 6 mm; the bound is the force of a strain of 1e-11
    assert np.abs(model.forces(x)).max() < 1e-8 * force_scale(model)
    assert model.inverted == 0


def test_forces_are_the_negative_energy_gradient(model, trunk):
    rng = np.random.default_rng(1)
    x = (trunk.nodes + 2e-4 * rng.normal(size=trunk.nodes.shape)) @ rotation([1, 0, 1], 0.5).T
    f = model.forces(x)
    d = 1e-8 * rng.normal(size=x.shape)
    dE = (model.energy(x + d) - model.energy(x - d)) / 2
    assert dE == pytest.approx(-(f * d).sum(), rel=1e-5)


def test_kernel_rotations_are_the_polar_rotations(model, trunk):
    rng = np.random.default_rng(2)
    x = (trunk.nodes + 3e-4 * rng.normal(size=trunk.nodes.shape)) @ rotation([0, 1, 0], 2.0).T
    model.forces(x)
    np.testing.assert_allclose(model.R, polar_rotation(model.deformation_gradient(x)), atol=1e-11)


def test_inverted_element_is_counted_and_gets_a_proper_rotation(model, trunk):
    x = trunk.nodes.copy()
    t = trunk.tets[0]
    x[t[3]] = x[t[:3]].mean(axis=0) - (x[t[3]] - x[t[:3]].mean(axis=0))   # push node 3 through its face
    model.forces(x)
    assert model.inverted >= 1
    assert np.linalg.det(model.R[0]) == pytest.approx(1.0, abs=1e-12)


def test_stiffness_product_matches_assembled_matrix(model, trunk):
    rng = np.random.default_rng(3)
    x = (trunk.nodes + 2e-4 * rng.normal(size=trunk.nodes.shape)) @ rotation([3, 1, 0], 0.7).T
    model.forces(x)
    K = model.stiffness_matrix(model.tangent_state())
    dx = rng.normal(size=x.shape)
    Kdx = K @ dx.ravel()
    np.testing.assert_allclose(model.stiffness_product(dx).ravel(), Kdx, atol=1e-10 * np.abs(Kdx).max())
    assert abs(K - K.T).max() < 1e-9 * abs(K).max()


def test_rest_stiffness_annihilates_rigid_modes_and_is_positive_otherwise(model, trunk):
    K0 = model.stiffness_matrix()
    X = trunk.nodes - trunk.nodes.mean(axis=0)
    for mode in [np.tile(e, (trunk.n_nodes, 1)) for e in np.eye(3)] + \
                [np.cross(axis, X) for axis in np.eye(3)]:
        assert np.abs(K0 @ mode.ravel()).max() < 1e-9 * abs(K0).max() * np.abs(mode).max()
    rng = np.random.default_rng(4)
    v = rng.normal(size=3 * trunk.n_nodes)
    assert v @ (K0 @ v) > 0


def test_tangent_product_is_the_force_derivative_at_a_stretched_state(trunk):
    """-df/dx dx by central differences = the tangent product, where no element's Hessian is clamped
    (a uniform stretch, 5 % across and 20 % along, with a small random perturbation: every element in
    tension, every fibre taut; at I_4 = 1 the fibre law has a kink that differences cannot see across)."""
    law = LAWS['yeoh+fibres']
    model = Elasticity(trunk.nodes, trunk.tets, law, fibre=hoop(trunk))
    rng = np.random.default_rng(6)
    x = trunk.nodes @ np.diag([1.05, 1.05, 1.2]).T + 1e-5 * rng.normal(size=trunk.nodes.shape)
    dx = 1e-7 * rng.normal(size=x.shape)
    model.forces(x)
    Kdx = model.stiffness_product(dx)
    fd = -(model.forces(x + dx) - model.forces(x - dx)) / 2
    assert np.abs(Kdx - fd).max() < 1e-4 * np.abs(fd).max()


def test_material_and_fibre_validation(trunk):
    with pytest.raises(ValueError, match='inverted or degenerate'):
        m = bar_mesh(0.01, 0.1, 1, 2)
        Elasticity(m.nodes, m.tets[:, [1, 0, 2, 3]], LAWS['corotational'])
    with pytest.raises(ValueError, match='unit vectors'):
        Elasticity(trunk.nodes, trunk.tets, LAWS['yeoh+fibres'], fibre=2 * hoop(trunk))
    with pytest.raises(ValueError, match='region'):
        Elasticity(trunk.nodes, trunk.tets, [LAWS['corotational']], region=np.ones(trunk.n_tets, int))


@pytest.mark.parametrize('name', ['corotational', 'neo-hookean'])
def test_cantilever_tip_load_converges_to_timoshenko_beam_theory(name):
    """Tip load P on a square bar clamped at its base (gravity off, small deflection).

    Reference: Euler-Bernoulli P L^3 / (3 E I) plus the Timoshenko shear term
    P L / (kappa G A), kappa = 10 (1 + nu) / (12 + 11 nu) (about 0.8 % here).
    Linear tetrahedra are too stiff in bending and converge at first order in h,
    so the check is: stiffer than theory, within 8 % on the fine bar, and the
    error at least 1.6x smaller when h halves.
    """
    E_bar, nu, b, L, P = 1e6, 0.3, 0.01, 0.1, 1e-3
    I, G = b**4 / 12, E_bar / (2 * (1 + nu))
    kappa = 10 * (1 + nu) / (12 + 11 * nu)
    reference = P * L**3 / (3 * E_bar * I) + P * L / (kappa * G * b * b)
    errors = []
    for n in (4, 8):
        m = bar_mesh(b, L, n, 10 * n)
        law = CorotationalLinear(young=E_bar, poisson=nu) if name == 'corotational' else \
            Yeoh.neo_hookean(E_bar / (2 * (1 + nu)), nu)
        model = Elasticity(m.nodes, m.tets, law)
        mass = lumped_masses(m.nodes, m.tets, 1000.0)
        load = np.zeros_like(m.nodes)
        load[m.cap_top, 0] = P / len(m.cap_top)
        x, _ = static_equilibrium(mass, model, m.fixed, lambda _x: load, m.nodes.copy())
        tip = (x[m.cap_top, 0] - m.nodes[m.cap_top, 0]).mean()
        errors.append((reference - tip) / reference)
    assert 0 < errors[1] < 0.08
    assert errors[0] > 1.6 * errors[1]


def test_the_parallel_element_loops_give_the_serial_result(model, trunk):
    """The element blocks summed per thread (2 threads) equal one block (1 thread): forces and products."""
    import numba
    rng = np.random.default_rng(5)
    x = trunk.nodes + 1e-3 * rng.normal(size=trunk.nodes.shape)
    dx = 1e-4 * rng.normal(size=trunk.nodes.shape)
    results = []
    for threads in (1, 2):
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        try:
            results.append((model.forces(x), model.stiffness_product(dx), model.node_rotations()))
        finally:
            numba.set_num_threads(1)
    for serial, parallel in zip(*results):
        np.testing.assert_allclose(parallel, serial, rtol=1e-12, atol=1e-12 * np.abs(serial).max())
