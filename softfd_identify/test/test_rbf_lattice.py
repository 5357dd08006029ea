"""RBF lattice: the local evaluation against the dense formula (paper eq. 7)."""

import numpy as np
import pytest

from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice


@pytest.mark.parametrize('spec', [LatticeSpec(dim=2, n_per_dim=9), LatticeSpec(dim=3, n_per_dim=7, eta=0.4),
                                  LatticeSpec(dim=4, n_per_dim=9, cutoff=1e-8)])
def test_active_nodes_match_the_dense_formula_within_the_dropped_mass(spec):
    lattice = RBFLattice(spec)
    rng = np.random.default_rng(0)
    w = rng.normal(size=spec.n_nodes)
    for z in rng.uniform(-1.2, 1.2, size=(50, spec.dim)):
        dense = lattice.dense(z)
        idx, s = lattice.active(z)
        np.testing.assert_allclose(s, dense[idx], rtol=1e-12)          # the same values where kept
        assert np.all(dense[idx] >= spec.cutoff * (1 - 1e-12))
        dropped = np.setdiff1d(np.arange(spec.n_nodes), idx)
        assert np.all(dense[dropped] < spec.cutoff)                       # and every node above it kept
        assert lattice.dropped_mass(z) == pytest.approx(dense[dropped].sum(), abs=1e-12)
        # the network output differs from the dense one by at most max|w| * dropped mass
        assert abs(w[idx] @ s - w @ dense) <= np.abs(w).max() * dense[dropped].sum() + 1e-12


def test_paper_lattice_keeps_all_but_a_thousandth_of_the_mass():
    lattice = RBFLattice(LatticeSpec())          # 9^6 nodes, eta 0.25, cutoff 1e-5
    assert lattice.spec.n_nodes == 531441
    rng = np.random.default_rng(1)
    for z in rng.uniform(-1, 1, size=(20, 6)):
        idx, s = lattice.active(z)
        assert lattice.dropped_mass(z) < 1e-3 * (s.sum() + lattice.dropped_mass(z))
        assert len(idx) < 0.02 * lattice.spec.n_nodes


def test_bad_inputs_are_refused():
    lattice = RBFLattice(LatticeSpec(dim=2, n_per_dim=5))
    with pytest.raises(ValueError, match='2 finite numbers'):
        lattice.active(np.array([0.1, np.nan]))
    with pytest.raises(ValueError, match='invalid lattice'):
        LatticeSpec(eta=0.0)
