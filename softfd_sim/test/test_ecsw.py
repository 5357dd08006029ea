"""ECSW's sparse non-negative least squares (`softfd_sim.ecsw.sparse_nnls`)."""

import numpy as np
import pytest

from softfd_sim.ecsw import sparse_nnls


def test_recovers_a_sparse_non_negative_combination_exactly():
    rng = np.random.default_rng(3)
    G = rng.normal(size=(60, 200))
    x_true = np.zeros(200)
    x_true[[7, 40, 41, 150, 199]] = [0.5, 2.0, 1.0, 3.0, 0.25]
    x = sparse_nnls(G, G @ x_true, tol=1e-10)
    np.testing.assert_allclose(x, x_true, atol=1e-9)


def test_stops_at_the_tolerance_with_fewer_terms_than_a_tighter_one_needs():
    rng = np.random.default_rng(4)
    G = np.abs(rng.normal(size=(80, 300)))          # like cells' contributions: many similar columns
    b = G.sum(axis=1)
    loose, tight = sparse_nnls(G, b, tol=0.05), sparse_nnls(G, b, tol=0.001)
    for x, tol in ((loose, 0.05), (tight, 0.001)):
        assert np.all(x >= 0)
        assert np.linalg.norm(G @ x - b) <= tol * np.linalg.norm(b)
    assert 0 < np.count_nonzero(loose) < np.count_nonzero(tight) <= 80


def test_a_target_no_non_negative_combination_reaches_is_refused():
    G = np.abs(np.random.default_rng(5).normal(size=(20, 30)))
    with pytest.raises(RuntimeError, match='no cell lowers the residual'):
        sparse_nnls(G, -G.sum(axis=1), tol=0.01)
    with pytest.raises(RuntimeError, match='with 2 cells, above the tolerance'):
        sparse_nnls(G, G.sum(axis=1), tol=1e-6, max_terms=2)


def test_bad_arguments_raise():
    G = np.ones((4, 3))
    with pytest.raises(ValueError, match='finite G'):
        sparse_nnls(G, np.ones(5), 0.1)
    with pytest.raises(ValueError, match='finite G'):
        sparse_nnls(np.full((4, 3), np.nan), np.ones(4), 0.1)
    with pytest.raises(ValueError, match='tolerance must be in'):
        sparse_nnls(G, np.ones(4), 1.5)
