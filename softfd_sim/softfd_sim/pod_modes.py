"""POD modes of a snapshot matrix: its leading left singular vectors (paper eqs. 4-6).

    S = V Sigma Omega^T (economy SVD),   V_r = the first r columns of V,

r from a count or from the captured energy sum_{k<=r} sigma_k^2 / sum_k sigma_k^2 >= energy, and never above
the snapshots' numerical rank (a mode beyond it is an arbitrary direction of round-off). Used by both model
reductions: the identifier's state (`softfd_identify.pod`) and the simulator's displacement
(`softfd_sim.reduced_model`, in the mass metric).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def modes(S: np.ndarray, r: int | None = None, energy: float | None = None):
    """Leading left singular vectors of S (n, s).

    Exactly one of ``r`` (a mode count) and ``energy`` (a fraction in (0, 1]) selects the count.
    Returns (V_r (n, r), sigma (min(n, s),), the captured energy fraction of V_r).
    """
    if (r is None) == (energy is None):
        raise ValueError('give either a mode count r or an energy fraction')
    S = np.asarray(S, float)
    if S.ndim != 2:
        raise ValueError(f'snapshot matrix must be 2-D, got shape {S.shape}')
    if not np.all(np.isfinite(S)):
        raise ValueError('snapshot matrix has non-finite entries')
    U, sigma, _ = scipy.linalg.svd(S, full_matrices=False, lapack_driver='gesdd', check_finite=False)
    cumulative = np.cumsum(sigma ** 2) / max(np.sum(sigma ** 2), np.finfo(float).tiny)
    if r is None:
        if not 0 < energy <= 1:
            raise ValueError(f'energy fraction must be in (0, 1], got {energy}')
        r = int(np.searchsorted(cumulative, energy - 1e-15) + 1)
    rank = int(np.sum(sigma > 1e-10 * sigma[0])) if len(sigma) and sigma[0] > 0 else 0
    if not 1 <= r <= rank:
        raise ValueError(f'mode count must be in [1, {rank}] (the snapshots\' rank), got {r}')
    return U[:, :r], sigma, float(cumulative[r - 1])
