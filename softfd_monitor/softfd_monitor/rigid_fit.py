"""Least-squares rigid fit of a marker template, with occlusion and outlier handling.

Given the template (marker positions in the cap frame) and one frame of
labelled, possibly occluded markers, find the rigid transform (R, t) with
observed ~ R template + t (Kabsch/Horn, `softfd_sim.rigid.kabsch`) on the
visible markers. If the RMS residual exceeds ``max_residual``, the marker
with the largest residual is dropped and the fit repeated, down to
``min_markers`` (3: a rigid pose needs three non-collinear points). A marker
swapped with another, or a ghost, has a residual of the order of the marker
spacing, far above the mocap noise, so it goes first. Fewer than
``min_markers`` usable markers, or a residual still too large: no pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softfd_sim.rigid import kabsch


@dataclass(frozen=True)
class RigidFit:
    valid: bool
    R: np.ndarray            # (3, 3), cap frame -> observation frame
    t: np.ndarray            # (3,), m
    rms: float               # RMS residual of the markers used, m (NaN if no fit)
    used: np.ndarray         # (K,) bool
    rejected: np.ndarray     # (K,) bool: visible but dropped as outliers
    reason: str = ''


def fit_template(template: np.ndarray, observed: np.ndarray, visible: np.ndarray,
                 max_residual: float, min_markers: int = 3) -> RigidFit:
    """Fit ``template`` (K, 3) to ``observed`` (K, 3) over the ``visible`` (K,) markers."""
    usable = np.asarray(visible, bool) & np.all(np.isfinite(observed), axis=1)
    used = usable.copy()
    rejected = np.zeros_like(used)
    while True:
        if used.sum() < min_markers:
            return RigidFit(False, np.eye(3), np.full(3, np.nan), float('nan'), used, rejected,
                            f'{int(used.sum())} usable markers, {min_markers} needed')
        R, t = kabsch(template[used], observed[used])
        residual = np.linalg.norm(template @ R.T + t - observed, axis=1)
        rms = float(np.sqrt(np.mean(residual[used] ** 2)))
        if rms <= max_residual:
            return RigidFit(True, R, t, rms, used, rejected)
        if used.sum() == min_markers:
            return RigidFit(False, R, t, rms, used, rejected,
                            f'fit residual {1e3 * rms:.2f} mm exceeds {1e3 * max_residual:.2f} mm')
        worst = np.flatnonzero(used)[np.argmax(residual[used])]
        used[worst], rejected[worst] = False, True
