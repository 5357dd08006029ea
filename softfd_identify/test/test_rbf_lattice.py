"""RBF lattice: the local evaluation against the dense formula (paper eq. 7)."""

import numpy as np
import pytest

from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice, factors, runs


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


@pytest.mark.parametrize('cutoff, share', [(1e-4, 6e-3), (1e-5, 1e-3)])
def test_paper_lattice_keeps_all_but_a_small_share_of_the_mass(cutoff, share):
    lattice = RBFLattice(LatticeSpec(cutoff=cutoff))          # 9^6 nodes, eta 0.25
    assert lattice.spec.n_nodes == 531441
    rng = np.random.default_rng(1)
    for z in rng.uniform(-1, 1, size=(20, 6)):
        idx, s = lattice.active(z)
        assert lattice.dropped_mass(z) < share * (s.sum() + lattice.dropped_mass(z))
        assert len(idx) < 0.02 * lattice.spec.n_nodes


@pytest.mark.parametrize('parts', [2, 3])
def test_the_threads_shares_of_the_runs_partition_the_active_nodes(parts):
    lattice = RBFLattice(LatticeSpec(dim=4, n_per_dim=9, cutoff=1e-5))
    spec = lattice.spec
    for z in np.random.default_rng(2).uniform(-1.1, 1.1, size=(20, 4)):
        a, g, *rows = lattice.run_buffers()
        base, first, last, product = (row[0] for row in rows)
        factors(z, -1.0, spec.spacing, lattice.inv_eta2, a, g)
        shares = []
        for part in range(parts):
            count = runs(z, a, g, -1.0, spec.spacing, lattice.a_max, part, parts, base, first, last, product)
            nodes = np.concatenate([base[q] + np.arange(first[q], last[q] + 1) for q in range(count)] or [[]])
            assert np.all(nodes // spec.n_per_dim ** 3 % parts == part)      # k_0 = part (mod parts)
            shares.append(nodes.astype(np.int64))
        np.testing.assert_array_equal(np.sort(np.concatenate(shares)), lattice.active(z)[0])


def test_bad_inputs_are_refused():
    lattice = RBFLattice(LatticeSpec(dim=2, n_per_dim=5))
    with pytest.raises(ValueError, match='2 finite numbers'):
        lattice.active(np.array([0.1, np.nan]))
    with pytest.raises(ValueError, match=r'2 numbers \(last axis\), got shape \(3,\)'):
        lattice.active(np.zeros(3))
    with pytest.raises(ValueError, match=r'one lattice input \(2,\), got shape \(4, 2\)'):
        lattice.active(np.zeros((4, 2)))
    with pytest.raises(ValueError, match='invalid lattice'):
        LatticeSpec(eta=0.0)


def test_the_weighted_sum_over_the_runs_is_the_sum_over_the_active_nodes():
    """`weighted_sum` (the model's evaluation, walking the runs) adds exactly what a sum over `active`'s list
    adds, in the same order: nodes without a row (row_of < 0) contribute nothing; float32 rows summed in
    float64; a non-finite input is refused as `active` refuses it."""
    lattice = RBFLattice(LatticeSpec(dim=4, n_per_dim=7, eta=0.3))
    rng = np.random.default_rng(11)
    n = lattice.spec.n_nodes
    row_of = np.where(rng.random(n) < 0.6, 0, -1).astype(np.int32)
    kept = np.flatnonzero(row_of >= 0)
    row_of[kept] = np.arange(len(kept), dtype=np.int32)
    W1 = rng.standard_normal((len(kept), 4)).astype(np.float32)
    W2 = rng.standard_normal((len(kept), 12)).astype(np.float32)
    for z in rng.uniform(-1.2, 1.2, (5, 4)):
        f1, f2 = np.full(4, 0.5), np.zeros(12)
        lattice.weighted_sum(z, row_of, W1, W2, f1, f2)
        idx, s = lattice.active(z)
        ref1, ref2 = np.full(4, 0.5), np.zeros(12)
        for i, si in zip(idx, s):
            if row_of[i] >= 0:
                ref1 += si * W1[row_of[i]].astype(float)
                ref2 += si * W2[row_of[i]].astype(float)
        np.testing.assert_allclose(f1, ref1, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(f2, ref2, rtol=1e-13, atol=1e-13)
    with pytest.raises(ValueError, match='finite'):
        lattice.weighted_sum(np.array([0.0, np.nan, 0.0, 0.0]), row_of, W1, W2, f1, f2)
