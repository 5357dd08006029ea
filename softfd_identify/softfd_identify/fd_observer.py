"""The FD observer of paper eq. (19), driven by a constant model (eq. 16).

    x_bar' = K_y (y_bar - y) + W1_bar^T S(x_bar) + W2_bar^T S(x_bar) u,   y_bar = y_ref + C_r x_bar,

with K_y = -gain C_r^-1 (the paper: gain 2), so that K_y C_r = -gain I has
eigenvalues < 0 as eq. (19) requires. y is taken about the basis's y_ref,
as in the identifier. Advanced by forward Euler with y held over the step
(sub-steps no longer than ``max_step``, so irregular sample spacing stays
stable and accurate) and u held, or given per sub-step (its mean over the
sub-step: `softfd_monitor.command_history`). gain = 0 gives the open-loop
model prediction; ``feedback_for`` ends the output injection part-way
through a step, so a gap in the measurements is bridged by the model alone
instead of pulling x_bar towards an old y.

It lives beside the model (not in softfd_monitor) because `evaluate` uses it
too; `softfd_monitor.fault_detector` builds the residuals and decisions on it.
"""

from __future__ import annotations

import numpy as np


class FDObserver:
    """Eq. (19) on a `ConstantModel`; ``gain`` (1/s) >= 0, ``max_step`` s."""

    def __init__(self, model, gain: float = 2.0, max_step: float = 0.01):
        if not (np.isfinite(gain) and gain >= 0 and max_step > 0):
            raise ValueError(f'FD observer needs gain >= 0 and max_step > 0, got {gain}, {max_step}')
        C_r = np.asarray(model.C_r, float)
        if C_r.shape[0] != C_r.shape[1] or np.linalg.matrix_rank(C_r) < C_r.shape[1]:
            raise ValueError(f'the FD observer needs a square, full-rank C_r; got {C_r.shape}')
        self.model, self.gain, self.max_step = model, float(gain), float(max_step)
        self.C_r, self.C_inv = C_r, np.linalg.inv(C_r)
        self.K_y = -self.gain * self.C_inv
        self.y_ref = np.asarray(model.y_ref, float)
        self.x_bar = None

    def reset(self, y: np.ndarray) -> None:
        """Start at the state whose output is y: x_bar = C_r^-1 (y - y_ref)."""
        self.x_bar = self.C_inv @ (np.asarray(y, float) - self.y_ref)

    @property
    def y_bar(self) -> np.ndarray:
        return self.y_ref + self.C_r @ self.x_bar

    def substeps(self, dt: float) -> int:
        """The number of equal sub-steps `step` takes over dt s."""
        return max(1, int(np.ceil(dt / self.max_step - 1e-9)))

    def step(self, y: np.ndarray, u: np.ndarray, dt: float, feedback_for: float = np.inf) -> np.ndarray:
        """Advance x_bar by dt s with y (p,) held; u (m,) held or (substeps(dt), m) one per sub-step.

        Output injection K_y (y_bar - y) acts in the sub-steps that start less than ``feedback_for`` s
        into the step; after that the model runs open loop. Returns the new x_bar."""
        if self.x_bar is None:
            raise RuntimeError('reset(y) first')
        y, u = np.asarray(y, float), np.asarray(u, float)
        n = self.substeps(dt)
        h = dt / n
        u = np.broadcast_to(u, (n, u.shape[-1]))
        for j in range(n):
            f, g = self.model.f_g(self.x_bar)
            if j * h < feedback_for:
                self.x_bar = self.x_bar + h * (self.K_y @ (self.y_bar - y) + f + g @ u[j])
            else:
                self.x_bar = self.x_bar + h * (f + g @ u[j])
        return self.x_bar
