"""The constant model file: compact storage, evaluation equal to the full weights, refusals."""

from types import SimpleNamespace

import numpy as np
import pytest

from softfd_identify.model import VERSION, ConstantModel
from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice
from softfd_sim import npz_io

SPEC = LatticeSpec(dim=3, n_per_dim=7, eta=0.35, cutoff=1e-8)
BASIS = SimpleNamespace(C_r=np.eye(3), y_ref=np.zeros(3), x_center=np.full(3, 0.1), x_scale=np.full(3, 2.0),
                        basis_id='b' * 64)


def model_and_full_weights(seed=0):
    rng = np.random.default_rng(seed)
    N = SPEC.n_nodes
    reached = rng.random(N) < 0.3
    W1 = np.where(reached[:, None], rng.normal(size=(N, 3)), 0.0)
    W2 = np.where(reached[:, None, None], rng.normal(size=(N, 3, 2)), 0.0)
    return ConstantModel.from_weights(SPEC, W1, W2, reached, BASIS), W1, W2


def test_model_evaluates_like_the_full_weights_and_round_trips(tmp_path):
    model, W1, W2 = model_and_full_weights()
    lattice = RBFLattice(SPEC)
    for x in np.random.default_rng(1).uniform(-2, 2, size=(20, 3)):
        S = lattice.dense((x - BASIS.x_center) / BASIS.x_scale)
        f, g = model.f_g(x)
        # single-precision weights: relative 1e-7 of each term
        np.testing.assert_allclose(f, W1.T @ S, atol=1e-6 * np.abs(W1).max() * S.sum())
        np.testing.assert_allclose(g, np.einsum('nrm,n->rm', W2, S), atol=1e-6 * np.abs(W2).max() * S.sum())
    model_id = model.save(tmp_path / 'model.npz', {'source': 'test'})
    loaded = ConstantModel.load(tmp_path / 'model.npz')
    assert loaded.model_id == model_id and loaded.basis_id == BASIS.basis_id and loaded.spec == SPEC
    x = np.array([0.3, -0.2, 0.5])
    np.testing.assert_array_equal(loaded.f_g(x)[0], model.f_g(x)[0])


def test_inconsistent_model_file_is_refused(tmp_path):
    model, _, _ = model_and_full_weights()
    model.nodes = model.nodes[::-1].copy()          # not sorted: not a valid compact index
    model.save(tmp_path / 'bad.npz')
    with pytest.raises(npz_io.FileFormatError, match='do not fit its lattice'):
        ConstantModel.load(tmp_path / 'bad.npz')


def test_affine_rows_add_to_the_network_round_trip_and_a_version_1_file_has_none(tmp_path):
    model, W1, W2 = model_and_full_weights()
    rng = np.random.default_rng(2)
    A1, A2 = rng.normal(size=(4, 3)), rng.normal(size=(4, 3, 2))
    affine = ConstantModel.from_weights(SPEC, W1, W2, np.abs(W1).sum(1) > 0, BASIS, A1_bar=A1, A2_bar=A2)
    x = np.array([0.3, -0.2, 0.5])
    phi = np.r_[(x - BASIS.x_center) / BASIS.x_scale, 1.0]
    f0, g0 = model.f_g(x)
    f, g = affine.f_g(x)
    np.testing.assert_allclose(f - f0, phi @ A1, rtol=1e-6)
    np.testing.assert_allclose(g - g0, np.einsum('k,krm->rm', phi, A2), rtol=1e-6)
    affine.save(tmp_path / 'affine.npz')
    np.testing.assert_array_equal(ConstantModel.load(tmp_path / 'affine.npz').f_g(x)[0], f)
    # a version-1 file (written before the affine rows existed) loads as the paper's model
    arrays, meta, _ = npz_io.load(tmp_path / 'affine.npz', 'model', (VERSION,))
    old = {k: v for k, v in arrays.items() if k not in ('A1_bar', 'A2_bar')}
    npz_io.save(tmp_path / 'v1.npz', 'model', 1, old, meta, compress=True)
    v1 = ConstantModel.load(tmp_path / 'v1.npz')
    assert v1.A1_bar.shape == (0, 3) and v1.A2_bar.shape == (0, 3, 2)
    np.testing.assert_allclose(v1.f_g(x)[0], f0, rtol=1e-6)
    with pytest.raises(ValueError, match=r'affine weights must be \(r \+ 1, r\)'):
        ConstantModel.from_weights(SPEC, W1, W2, np.abs(W1).sum(1) > 0, BASIS, A1_bar=A1[:3], A2_bar=A2[:3])
