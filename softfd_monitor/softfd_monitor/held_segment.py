"""Which segment a restraint holds, from the chamber pressures: the held column's chamber no longer moves the tip.

The model bank tells a stuck segment's type but hardly its segment (`fault_isolator`): the three
segments are parallel columns under one cap, and holding any one holds the cap. What still moves is
small (0.1-2 mm against the healthy trunk's 5-45 mm over the same seconds) and it is the free
columns that move it: a chamber's pressure still bends or lifts the cap through its own column unless
that column is the one held. So over the seconds after the detection, with the tip's displacement
dy(t) = y_pos(t) - y_pos(t_0) (m) regressed on the chamber pressures' changes dp(t) = p(t) - p(t_0)
(Pa) by least squares,

    dy(t) ~ G^T dp(t) + c,     G (3 chambers x 3 coordinates, m/Pa),

the held segment is the chamber whose gain ||G_j|| (the row's norm) is the smallest, answered when the
second smallest is at least ``margin`` times it and every chamber's pressure swung by at least
``swing`` Pa over the window (a chamber whose pressure stood still has no gain to estimate).

Measured in the demo's plant (docs/fault_detection.md section 8): the simulator's true tip and
pressures name the held segment in 18 of 18 runs over 3 s after the onset; mocap_state's estimated
tip (0.1 mm marker noise) with the pressures, 18 of 18 over 3 s, 10 of 18 over 1 s. The commands u
alone do not do it (8 of 18 with u low-pass filtered at 0.3-1 s): the pressure is no linear filter of
the duty (pumps stall, valves, a stuck column's chamber stiffens). So this needs chamber pressure
sensors (``ActuatorState.pressure_known``); the prototype has none, and then the bank's answer stands.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HeldSegment:
    """The answer: ``segment`` (None: not told), ``gains`` (3,) ||G_j|| in m/Pa, ``ratio`` the second smallest
    gain over the smallest, ``reason`` for a None."""

    segment: int | None
    gains: np.ndarray
    ratio: float
    reason: str


def held_segment(t_y: np.ndarray, y_pos: np.ndarray, t_p: np.ndarray, p: np.ndarray,
                 margin: float = 1.2, swing: float = 2000.0) -> HeldSegment:
    """The segment held, from the tip positions and the chamber pressures over one window.

    Parameters
    ----------
    t_y : (k,) s, increasing: the stamps of the tip positions.
    y_pos : (k, 3) m: the tip's position (end_effector's x, y, z).
    t_p : (l,) s, increasing: the stamps of the pressures (interpolated at t_y; tip samples outside
        [t_p[0], t_p[-1]] are not used).
    p : (l, n_chambers) Pa: the chamber gauge pressures.
    margin : the second smallest gain over the smallest for an answer (>= 1).
    swing : Pa: the least range every chamber's pressure must cover over the used samples.
    """
    t_y, y_pos, t_p, p = (np.asarray(a, float) for a in (t_y, y_pos, t_p, p))
    n = p.shape[1] if p.ndim == 2 else 0
    nan = np.full(n, np.nan)
    if len(t_p) < 2 or len(t_y) < 2:
        return HeldSegment(None, nan, np.nan, 'too few samples')
    used = (t_y >= t_p[0]) & (t_y <= t_p[-1])
    if used.sum() < 4 * (n + 1):
        return HeldSegment(None, nan, np.nan, f'{int(used.sum())} tip samples with pressures, too few')
    dp = np.column_stack([np.interp(t_y[used], t_p, p[:, j]) for j in range(n)])
    dp -= dp[0]
    swung = np.ptp(dp, axis=0)
    if swung.min() < swing:
        return HeldSegment(None, nan, np.nan, f'chamber {int(np.argmin(swung))} pressure swung by '
                                              f'{swung.min():.0f} Pa, less than {swing:g}')
    dy = y_pos[used] - y_pos[used][0]
    G, *_ = np.linalg.lstsq(np.column_stack([dp, np.ones(len(dp))]), dy, rcond=None)
    gains = np.linalg.norm(G[:n], axis=1)
    order = np.argsort(gains)
    ratio = float(gains[order[1]] / gains[order[0]]) if gains[order[0]] > 0 else np.inf
    if ratio < margin:
        return HeldSegment(None, gains, ratio, f'the two smallest gains within {margin:g}x ({ratio:.2f})')
    return HeldSegment(int(order[0]), gains, ratio, 'its chamber moves the tip least')
