"""Identifiers (eqs. 15-18): the lazy fast path against the dense equations, learning, the observer."""

import numpy as np
import pytest

from softfd_identify.identifier import HighGainObserver, IdentifierParams, RBFIdentifier
from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice


def dense_reference(lattice, params, xs, us, average_from):
    """Eq. (15) step by step on the full weight arrays (sigma term explicit), and eq. (16); with
    ``params.affine`` the regressor is [S(x); x; 1] (the lattice input z = x here)."""
    N, r, m = lattice.spec.n_nodes + (lattice.spec.dim + 1) * params.affine, lattice.spec.dim, us.shape[1]
    W1, W2, x_hat = np.zeros((N, r)), np.zeros((N, r, m)), xs[0].copy()
    decay = np.exp(-params.gamma * params.sigma * params.dt)
    lam = params.gamma * params.sigma
    I1, I2, T = np.zeros_like(W1), np.zeros_like(W2), 0.0
    for k, (x, u) in enumerate(zip(xs, us)):
        S = lattice.dense(x)
        S[S < lattice.spec.cutoff] = 0.0
        if params.affine:
            S = np.r_[S, x, 1.0]
        e = x_hat - x
        x_hat = x_hat + params.dt * (params.K * e + W1.T @ S + np.einsum('nrm,n,m->r', W2, S, u))
        W1 = W1 - params.gamma * params.dt * params.P * np.outer(S, e)
        W2 = W2 - params.gamma * params.dt * params.P * np.einsum('n,r,m->nrm', S, e, u)
        if k >= average_from:     # exact integral of the decaying weights over the step
            I1 += W1 * (1 - decay) / lam
            I2 += W2 * (1 - decay) / lam
            T += params.dt
        W1, W2 = W1 * decay, W2 * decay
    return x_hat, W1, W2, I1 / T, I2 / T


def oscillating_inputs(steps: int):
    t = 0.01 * np.arange(steps)
    xs = np.column_stack([0.8 * np.sin(t), 0.7 * np.cos(1.3 * t)])
    us = np.random.default_rng(0).uniform(-1, 1, size=(steps, 2))
    return xs, us


# sigma = 40: alpha = exp(-Gamma sigma t) falls below 1e-4 every 16 steps, so the run crosses
# renormalisations (weights rescaled, integrals brought up to date) inside the averaging window
@pytest.mark.parametrize('sigma, threads, affine', [(0.05, 1, False), (0.05, 2, False), (0.05, 3, False),
                                                    (40.0, 2, False), (0.05, 2, True), (40.0, 1, True)])
def test_fast_identifier_equals_the_dense_equations(sigma, threads, affine):
    lattice = RBFLattice(LatticeSpec(dim=2, n_per_dim=7, eta=0.35, cutoff=1e-6))
    params = IdentifierParams(sigma=sigma, affine=affine)     # a strong sigma term, so that it matters
    xs, us = oscillating_inputs(800)
    ident = RBFIdentifier(lattice, 2, params, threads=threads)
    ident.reset(xs[0])
    for k, (x, u) in enumerate(zip(xs, us)):
        if k == 500:
            ident.start_averaging()
        ident.step(x, u)
    x_hat, W1, W2, W1_bar, W2_bar = dense_reference(lattice, params, xs, us, average_from=500)
    n = lattice.spec.n_nodes
    np.testing.assert_allclose(ident.x_hat, x_hat, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(ident.W1, W1[:n], rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(ident.W2, W2[:n], rtol=1e-9, atol=1e-13)
    W1_fast, W2_fast, A1_fast, A2_fast = ident.constant_weights()
    np.testing.assert_allclose(W1_fast, W1_bar[:n], rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(W2_fast, W2_bar[:n], rtol=1e-9, atol=1e-13)
    assert A1_fast.shape == (3 * affine, 2) and A2_fast.shape == (3 * affine, 2, 2)
    np.testing.assert_allclose(A1_fast, W1_bar[n:], rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(A2_fast, W2_bar[n:], rtol=1e-9, atol=1e-13)
    # the norms tracked from the steps' sums, against the weights themselves
    np.testing.assert_allclose(ident.weight_norms, (np.linalg.norm(W1), np.linalg.norm(W2)), rtol=1e-9)


def test_a_sequence_in_one_call_equals_step_by_step_and_thread_counts_agree():
    lattice = RBFLattice(LatticeSpec(dim=3, n_per_dim=9, eta=0.25, cutoff=1e-5))
    t = 0.01 * np.arange(600)
    xs = 0.7 * np.sin(np.outer(t, [1.0, 1.3, 1.7]) + [0.0, 1.0, 2.0])
    us = np.column_stack([np.sin(0.9 * t), np.cos(1.1 * t)])
    one, many = RBFIdentifier(lattice, 2, threads=2), RBFIdentifier(lattice, 2, threads=2)
    one.reset(xs[0])
    stepped = np.array([one.step(x, u) for x, u in zip(xs, us)])
    many.reset(xs[0])
    x_hat, norms = many.run(xs, us)
    np.testing.assert_array_equal(x_hat, stepped)              # the same arithmetic, call by call
    np.testing.assert_array_equal(many.Ws, one.Ws)
    W = one.alpha * one.Ws                                     # the lattice's rows and the affine ones
    assert one.n_affine == 4 and len(W) == lattice.spec.n_nodes + 4
    np.testing.assert_allclose(norms[-1], (np.linalg.norm(W[:, :3]), np.linalg.norm(W[:, 3:])), rtol=1e-9)
    single = RBFIdentifier(lattice, 2, threads=1)
    single.reset(xs[0])
    np.testing.assert_allclose(single.run(xs, us)[0], x_hat, rtol=1e-12, atol=1e-15)   # one sum reordered
    np.testing.assert_array_equal(single.reached, many.reached)
    with pytest.raises(ValueError, match=r'need X \(T, 3\) and U \(T, 2\)'):
        many.run(xs, us[:, :1])
    with pytest.raises(ValueError, match='finite'):
        many.run(np.full((2, 3), np.nan), us[:2])


def test_learns_f_and_g_of_a_scalar_system_on_its_recurrent_trajectory():
    """x' = -x + u, u = sin t + 0.5 sin(sqrt 3 t): f(x) = -x, g = 1 learnt where the orbit dwells."""
    lattice = RBFLattice(LatticeSpec(dim=1, n_per_dim=9, eta=0.25, cutoff=1e-10))
    ident = RBFIdentifier(lattice, 1, IdentifierParams.paper(gamma=5.0, K=-2.0))
    dt, x, t = 0.01, 0.0, 0.0
    for k in range(120_000):
        if k == 100_000:
            ident.start_averaging()
        u = np.array([np.sin(t) + 0.5 * np.sin(np.sqrt(3) * t)])
        ident.step(np.array([x]), u)
        x, t = x + dt * (-x + u[0]), t + dt
    W1_bar, W2_bar, _, _ = ident.constant_weights()
    for xv in (-0.4, -0.2, 0.0, 0.2, 0.4):
        S = lattice.dense(np.array([xv]))
        assert W1_bar[:, 0] @ S == pytest.approx(-xv, abs=0.02)
        assert W2_bar[:, 0, 0] @ S == pytest.approx(1.0, abs=0.02)


def test_with_the_affine_part_f_and_g_are_learnt_between_the_lattice_s_nodes():
    """x' = -2 x + u on a coarse, narrow lattice (5 nodes, eta 0.1: gaps between the Gaussians): the
    network alone cannot represent f(x) = -2 x between its nodes; with [S(x); x; 1] and no sigma term the
    regressor is persistently exciting along the orbit and the weights converge to the exact law."""
    lattice = RBFLattice(LatticeSpec(dim=1, n_per_dim=5, eta=0.1, cutoff=1e-10))
    dt, steps = 0.01, 200_000
    t = dt * np.arange(steps)
    U = (np.sin(t) + 0.5 * np.sin(np.sqrt(3) * t))[:, None]
    X = np.zeros((steps, 1))
    for k in range(1, steps):
        X[k] = X[k - 1] + dt * (-2 * X[k - 1] + U[k - 1])
    errors = {}
    for affine in (False, True):
        ident = RBFIdentifier(lattice, 1, IdentifierParams(gamma=5.0, K=-2.0, sigma=0.0, affine=affine))
        ident.reset(X[0])
        ident.run(X[:-10_000], U[:-10_000])
        ident.start_averaging()
        ident.run(X[-10_000:], U[-10_000:])
        W1_bar, W2_bar, A1_bar, A2_bar = ident.constant_weights()
        xv = np.linspace(-0.3, 0.3, 13)
        S, phi = np.array([lattice.dense(np.array([v])) for v in xv]), np.c_[xv, np.ones(13)][:, :len(A1_bar)]
        f = S @ W1_bar[:, 0] + phi @ A1_bar[:, 0]
        g = S @ W2_bar[:, 0, 0] + phi @ A2_bar[:, 0, 0]
        errors[affine] = max(np.abs(f + 2 * xv).max(), np.abs(g - 1.0).max())
    assert errors[True] < 0.01 and errors[False] > 0.3


def test_high_gain_observer_converges_at_its_gain():
    C_r = np.array([[2.0, 0.5], [0.0, 1.0]])
    obs = HighGainObserver(C_r, y_ref=np.array([1.0, 0.0]), gain=20.0, dt=0.01)
    x_true = np.array([0.3, -0.2])
    y = C_r @ x_true + [1.0, 0.0]
    obs.step(y + [0.1, 0.0])                      # a wrong first measurement
    for _ in range(10):
        x_check = obs.step(y)
    # error decays as exp(-gain t): after 0.1 s, e^-2 of the initial
    initial = np.linalg.solve(C_r, [0.1, 0.0])
    np.testing.assert_allclose(x_check - x_true, initial * np.exp(-20 * 0.1), rtol=1e-10)
    with pytest.raises(ValueError, match='full-rank C_r'):
        HighGainObserver(np.array([[1.0, 2.0], [2.0, 4.0]]), np.zeros(2))


def test_invalid_parameters_are_refused():
    with pytest.raises(ValueError, match='K < 0'):
        IdentifierParams(K=1.5)
    ident = RBFIdentifier(RBFLattice(LatticeSpec(dim=1, n_per_dim=5)), 1)
    with pytest.raises(RuntimeError, match='start_averaging'):
        ident.constant_weights()
