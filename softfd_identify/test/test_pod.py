"""POD: modes of synthetic low-rank data, Eckart-Young error, the basis file, and real trunk snapshots."""

import numpy as np
import pytest

from softfd_identify.pod import PODBasis, modes
from softfd_sim import npz_io, snapshots
from softfd_sim.input_program import InputProgram
from softfd_sim.trunk import TrunkSimulator


def low_rank(n, s, sigmas, seed=0):
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(n, len(sigmas))))
    W, _ = np.linalg.qr(rng.normal(size=(s, len(sigmas))))
    return U, U @ np.diag(sigmas) @ W.T


def test_modes_recover_the_subspace_and_the_error_is_the_discarded_singular_values():
    U, S = low_rank(500, 80, [10.0, 5.0, 2.0, 0.1, 0.05])
    V_r, sigma, energy = modes(S, r=3)
    np.testing.assert_allclose(sigma[:5], [10.0, 5.0, 2.0, 0.1, 0.05], rtol=1e-10)
    # the leading 3-D subspace is exact: projectors agree
    np.testing.assert_allclose(V_r @ V_r.T, U[:, :3] @ U[:, :3].T, atol=1e-10)
    # Eckart-Young: || S - V_r V_r^T S ||_F^2 = sum of the discarded sigma^2
    residual = S - V_r @ (V_r.T @ S)
    assert np.sum(residual ** 2) == pytest.approx(0.1 ** 2 + 0.05 ** 2, rel=1e-8)
    assert energy == pytest.approx(129 / (129 + 0.0125), rel=1e-12)


def test_energy_criterion_picks_the_smallest_sufficient_count():
    _, S = low_rank(200, 50, [3.0, 2.0, 1.0, 0.01])
    assert modes(S, energy=0.99)[0].shape[1] == 3
    assert modes(S, energy=1.0)[0].shape[1] == 4
    with pytest.raises(ValueError, match='either a mode count'):
        modes(S, r=2, energy=0.9)
    with pytest.raises(ValueError, match='non-finite'):
        modes(np.full((3, 3), np.nan), r=1)


@pytest.fixture(scope='module')
def trunk_snapshots():
    sim = TrunkSimulator('default')
    program = InputProgram.from_mapping({'type': 'sine', 'amplitude': 0.6, 'period': 2.0,
                                         'phase': [0.0, 2.0944, 4.1888]})
    return snapshots.record(sim, program, duration=2.0, every=2)


def test_trunk_basis_reconstructs_output_and_round_trips_its_file(trunk_snapshots, tmp_path):
    s = trunk_snapshots
    basis = PODBasis.fit(s['q'], s['v'], s['q_rest'], s['ee_nodes'])
    assert basis.r == 6 and basis.C_r.shape == (6, 6)
    x = basis.project(s['q'], s['v'])
    # the output through the reduced model: y ~ y_ref + C_r x_r, to a small fraction of the
    # end effector's range of motion (positions and velocities each; a channel that hardly moves,
    # like the vertical velocity here, is not reconstructed relative to itself by 3 modes)
    y_hat = basis.y_ref + x @ basis.C_r.T
    error = np.abs(y_hat - s['y']).max(axis=0)
    motion = s['y'].max(axis=0) - s['y'].min(axis=0)
    assert error[:3].max() < 0.02 * motion[:3].max()
    assert error[3:].max() < 0.05 * motion[3:].max()
    # three modes capture nearly all the deformation (paper Fig. 4: fast decay)
    assert basis.energy_q > 0.99
    z = basis.to_lattice(x)
    assert np.all(np.abs(z) <= 1.0 / 1.1 + 1e-12)          # training range inside the 10 % margin
    # one scale per group: the widest position mode and the widest velocity mode fill the lattice
    assert np.ptp(basis.x_scale[:3]) == 0 and np.ptp(basis.x_scale[3:]) == 0
    span = (z.max(axis=0) - z.min(axis=0)) / 2
    assert span[:3].max() == pytest.approx(1 / 1.1) and span[3:].max() == pytest.approx(1 / 1.1)
    path = tmp_path / 'basis.npz'
    basis_id = basis.save(path, {'source': 'test'})
    again = PODBasis.load(path)
    assert again.basis_id == basis_id
    np.testing.assert_array_equal(again.V_rq, basis.V_rq)
    with pytest.raises(npz_io.FileFormatError, match="a 'pod_basis' file, expected 'snapshots'"):
        snapshots.load(path)


def test_mismatched_snapshots_are_refused(trunk_snapshots):
    s = trunk_snapshots
    with pytest.raises(ValueError, match='snapshots must be'):
        PODBasis.fit(s['q'], s['v'][:, :-3], s['q_rest'], s['ee_nodes'])
