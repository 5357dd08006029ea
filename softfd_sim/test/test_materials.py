"""The constitutive laws pointwise: stress = energy gradient, tangent = stress gradient, closed forms."""

import numpy as np
import pytest

from softfd_sim.materials import CorotationalLinear, Yeoh, bulk_modulus
from uniaxial_stretch import uniaxial

YEOH = Yeoh(c1=12e3, c2=1.5e3, c3=-20.0, bulk=bulk_modulus(24e3, 0.45))
LAWS = {'yeoh': YEOH, 'neo-hookean': Yeoh.neo_hookean(30e3, 0.40),
        'corotational': CorotationalLinear(young=5e5, poisson=0.40),
        'yeoh+fibres': Yeoh(c1=12e3, c2=1.5e3, c3=-20.0, bulk=bulk_modulus(24e3, 0.45), fibre_modulus=1e6)}


def samples(n=40, spread=0.3, seed=0):
    rng = np.random.default_rng(seed)
    F = np.eye(3) + spread * rng.standard_normal((n, 3, 3))
    a = rng.standard_normal((n, 3))
    return F, a / np.linalg.norm(a, axis=1, keepdims=True)


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def central_difference(fun, F, h=1e-6):
    """d fun / dF_kl by central differences, stacked on two trailing axes."""
    out = []
    for k in range(3):
        for m in range(3):
            Fp, Fm = F.copy(), F.copy()
            Fp[..., k, m] += h
            Fm[..., k, m] -= h
            out.append((fun(Fp) - fun(Fm)) / (2 * h))
    out = np.stack(out, axis=-1)
    return out.reshape(out.shape[:-1] + (3, 3))


@pytest.mark.parametrize('name', LAWS)
def test_stress_is_the_energy_gradient(name):
    law = LAWS[name]
    F, a = samples()
    P = law.first_piola(F, a)
    P_fd = central_difference(lambda G: law.energy_density(G, a), F)
    assert np.abs(P - P_fd).max() < 1e-7 * np.abs(P).max()


@pytest.mark.parametrize('name', ['yeoh', 'neo-hookean', 'yeoh+fibres'])
def test_tangent_is_the_stress_gradient_where_the_hessian_is_positive_and_psd_everywhere(name):
    law = LAWS[name]
    F, a = samples(spread=0.25, seed=1)
    T = law.tangent(F, a)
    T_fd = central_difference(lambda G: law.first_piola(G, a), F)       # (n, 3, 3, 3, 3): dP_ij / dF_kl
    exact = np.linalg.eigvalsh(0.5 * (T_fd + np.swapaxes(np.swapaxes(T_fd, 1, 3), 2, 4)).reshape(-1, 9, 9))
    positive = exact.min(axis=1) > 1e-6 * np.abs(exact).max()
    assert positive.sum() >= 3, 'the sample set must hold some positive-definite points'
    scale = np.abs(T_fd).reshape(len(F), -1).max(axis=1)
    error = np.abs(T - T_fd).reshape(len(F), -1).max(axis=1) / scale
    assert error[positive].max() < 1e-6
    clamped = np.linalg.eigvalsh(T.reshape(-1, 9, 9))
    assert clamped.min() > -1e-9 * np.abs(clamped).max()                 # positive semi-definite always
    np.testing.assert_allclose(T.reshape(-1, 9, 9), np.swapaxes(T.reshape(-1, 9, 9), 1, 2), atol=1e-9 * scale.max())


def test_corotational_tangent_is_sofas_with_the_rotation_held_fixed():
    """dP = R C(sym(R^T dF)), C isotropic linear elasticity, R the polar rotation of F."""
    law = LAWS['corotational']
    F, _ = samples(spread=0.2, seed=3)
    mu = law.shear_modulus
    lam = law.young * law.poisson / ((1 + law.poisson) * (1 - 2 * law.poisson))
    U, _, Vt = np.linalg.svd(F)
    R = U @ Vt
    flip = np.linalg.det(R) < 0
    U[flip, :, 2] *= -1
    R[flip] = U[flip] @ Vt[flip]
    T = law.tangent(F)
    rng = np.random.default_rng(4)
    for _ in range(3):
        dF = rng.standard_normal((3, 3))
        e = np.transpose(R, (0, 2, 1)) @ dF
        e = 0.5 * (e + np.transpose(e, (0, 2, 1)))
        expected = R @ (lam * np.trace(e, axis1=1, axis2=2)[:, None, None] * np.eye(3) + 2 * mu * e)
        np.testing.assert_allclose(np.einsum('nijkl,kl->nij', T, dF), expected, atol=1e-9 * np.abs(expected).max())


@pytest.mark.parametrize('name', LAWS)
def test_rest_is_stress_free_and_the_small_strain_limit_is_linear_elasticity(name):
    law = LAWS[name]
    assert np.abs(law.first_piola(np.eye(3))).max() < 1e-9 * law.shear_modulus
    assert law.energy_density(np.eye(3)) == pytest.approx(0.0, abs=1e-12 * law.shear_modulus)
    mu = law.shear_modulus
    # isotropic part: C = lambda I x I + 2 mu sym;  bulk kappa = lambda + 2 mu / 3 (without fibres)
    if name == 'corotational':
        kappa = law.young / (3 * (1 - 2 * law.poisson))
    else:
        kappa = law.bulk
    lam = kappa - 2 * mu / 3
    eps = 1e-7 * np.array([[2.0, 0.5, -0.3], [0.5, -1.0, 0.7], [-0.3, 0.7, 1.5]])
    a = np.array([0.0, 1.0, 0.0])
    P = law.first_piola(np.eye(3) + eps, a)
    sigma = lam * np.trace(eps) * np.eye(3) + 2 * mu * eps
    if law.fibre_modulus:                  # eps_yy < 0: the fibre along y is slack, adds nothing
        assert eps[1, 1] < 0
    np.testing.assert_allclose(P, sigma, atol=1e-6 * np.abs(sigma).max())


@pytest.mark.parametrize('name', LAWS)
def test_laws_are_objective_and_isotropic(name):
    law = LAWS[name]
    F, a = samples(seed=2)
    Q = rotation([1, -2, 0.5], 1.1)
    W, P = law.energy_density(F, a), law.first_piola(F, a)
    np.testing.assert_allclose(law.energy_density(Q @ F, a), W, rtol=1e-9, atol=1e-9 * np.abs(W).max())
    np.testing.assert_allclose(law.first_piola(Q @ F, a), Q @ P, atol=1e-8 * np.abs(P).max())
    # isotropy of the matrix (and the fibre turning with the material): W(F Q^T, Q a) = W(F, a)
    np.testing.assert_allclose(law.energy_density(F @ Q.T, a @ Q.T), W, rtol=1e-9, atol=1e-9 * np.abs(W).max())


@pytest.mark.parametrize('name', ['yeoh', 'neo-hookean'])
def test_inverted_elements_have_a_finite_energy_and_are_pushed_back(name):
    """The stable form has no log J: at det F <= 0 energy and stress stay finite, and a step against
    the stress restores volume (dW/dJ < 0 below J = 1)."""
    law = LAWS[name]
    for F in (np.diag([1.0, 1.0, -0.3]), np.diag([0.5, 0.5, 0.0]), rotation([0, 0, 1], 0.4) @ np.diag([1.2, -0.8, 0.9])):
        W, P = law.energy_density(F), law.first_piola(F)
        assert np.isfinite(W) and np.all(np.isfinite(P))
        assert W > law.energy_density(np.eye(3))
        J0 = np.linalg.det(F)
        assert np.linalg.det(F - 1e-3 * P / law.shear_modulus) > J0


def test_uniaxial_stretch_to_1_5_follows_the_incompressible_yeoh_law():
    """Near incompressibility (kappa = 1000 mu) the stable Yeoh's nominal stress at lambda = 1.5 is the
    incompressible law P = 2 (lambda - lambda^-2) (C1 + 2 C2 (I1 - 3) + 3 C3 (I1 - 3)^2) within 2 %,
    and J -> 1 (lateral stretch lambda^-1/2)."""
    c1, c2, c3 = 12e3, 1.5e3, -20.0
    law = Yeoh(c1=c1, c2=c2, c3=c3, bulk=1000 * 2 * c1)
    for stretch in (1.1, 1.5):
        i1 = stretch**2 + 2 / stretch
        exact = 2 * (stretch - stretch**-2) * (c1 + 2 * c2 * (i1 - 3) + 3 * c3 * (i1 - 3) ** 2)
        P, t = uniaxial(law, stretch)
        assert P == pytest.approx(exact, rel=0.02)
        assert t == pytest.approx(stretch**-0.5, rel=2e-3)


@pytest.mark.parametrize('name', LAWS)
def test_the_tangent_as_a_quadratic_form_on_many_directions_is_the_tangent(name):
    """`tangent_form` (the reduced trunk's cell blocks, the SVD frame's closed form for YEOH): for r
    directions dF_k, Y^T HY = [dF_k : (dP/dF) dF_m], the law's clamped tangent, to round-off."""
    from softfd_sim.materials import tangent_form
    law = LAWS[name]
    F, a = samples(n=12, spread=0.25, seed=2)
    _, _, state = law.evaluate(F, a)
    T = law.tangent(F, a).reshape(-1, 9, 9)
    G = np.random.default_rng(5).standard_normal((9, 7))
    scratch = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((9, 9))
    for e in range(len(F)):
        Y, HY = np.empty((9, 7)), np.empty((9, 7))
        tangent_form(state[e], a[e], G, Y, HY, *scratch)
        exact = G.T @ T[e] @ G
        np.testing.assert_allclose(Y.T @ HY, exact, rtol=0, atol=1e-12 * np.abs(exact).max())


def test_fibres_resist_tension_only():
    law = LAWS['yeoh+fibres']
    matrix = LAWS['yeoh']
    a = np.array([1.0, 0.0, 0.0])
    pulled, pushed = np.diag([1.2, 1.0, 1.0]), np.diag([0.8, 1.0, 1.0])
    np.testing.assert_allclose(law.first_piola(pushed, a), matrix.first_piola(pushed, a))
    extra = law.first_piola(pulled, a) - matrix.first_piola(pulled, a)
    i4 = 1.2**2
    assert extra[0, 0] == pytest.approx(law.fibre_modulus / 2 * (i4 - 1) * 1.2, rel=1e-12)
    assert np.abs(extra).sum() == pytest.approx(abs(extra[0, 0]), rel=1e-12)
    # across the fibre, no stiffening: stretching along y feels the matrix only
    across = np.diag([1.0, 1.2, 1.0])
    np.testing.assert_allclose(law.first_piola(across, a), matrix.first_piola(across, a))


def test_parameters_are_validated():
    with pytest.raises(ValueError, match='C_10 > 0'):
        Yeoh(c1=-1.0, bulk=1e5)
    with pytest.raises(ValueError, match='C_10 > 0'):
        Yeoh(c1=1e4, bulk=1e5, fibre_modulus=-1.0)
    with pytest.raises(ValueError, match='Poisson'):
        CorotationalLinear(young=1e5, poisson=0.5)
    with pytest.raises(ValueError, match='Poisson'):
        bulk_modulus(1e4, 0.5)
