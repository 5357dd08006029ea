"""Baseline models the learned model is measured against (`evaluate`, issue #15), fitted on the same bags.

Each is a model of the outputs themselves, dy/dt = f(y, u) (y: x, y, z in m and vx, vy, vz in m/s;
u: the three commands), fitted on training series:

- ``linear``: f(y, u) = A y + B u + c, ordinary least squares on each step's difference quotient at
  the step's midpoint, with the command held over the step;
- ``sindy_linear``, ``sindy_quadratic``: SINDy with control (pysindy), a polynomial library of (y, u) of
  degree 1 or 2 and sequentially thresholded least squares, on smoothed finite-difference
  derivatives, fitted on standardised y (each channel over its training spread, so that one threshold
  suits metres and metres per second);
- ``persistence``: f = 0 (y held).

`OutputObserver` runs any of them the way `fd_observer.FDObserver` runs the learned model: eq. (19)
with C_r = I, y_bar' = -gain (y_bar - y) + f(y_bar, u), forward Euler in sub-steps of at most
``max_step``, y and u held over a step; gain 0 is the open-loop prediction. So `evaluate`'s two measures
are the same protocol for every model.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

Derivative = Callable[[np.ndarray, np.ndarray], np.ndarray]      # f(y (p,), u (m,)) -> dy/dt (p,)
NAMES = ('linear', 'sindy_linear', 'sindy_quadratic', 'persistence')


class OutputObserver:
    """y_bar' = -gain (y_bar - y) + f(y_bar, u); the interface of `FDObserver` (reset, y_bar, step)."""

    def __init__(self, f: Derivative, gain: float = 2.0, max_step: float = 0.01):
        if not (np.isfinite(gain) and gain >= 0 and max_step > 0):
            raise ValueError(f'observer needs gain >= 0 and max_step > 0, got {gain}, {max_step}')
        self.f, self.gain, self.max_step = f, float(gain), float(max_step)
        self.y_bar = None

    def reset(self, y: np.ndarray) -> None:
        self.y_bar = np.array(y, float)

    def step(self, y: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        n = max(1, int(np.ceil(dt / self.max_step - 1e-9)))
        h = dt / n
        for _ in range(n):
            self.y_bar = self.y_bar + h * (self.gain * (y - self.y_bar) + self.f(self.y_bar, u))
        return self.y_bar


def _midpoints(series: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Over every step of every series: y at its midpoint (k, p), the command held over it (k, m), and
    dy/dt there (k, p), (y_k+1 - y_k) / dt: second order in dt, with u where it acted."""
    return (np.vstack([(s.y[1:] + s.y[:-1]) / 2 for s in series]), np.vstack([s.u[:-1] for s in series]),
            np.vstack([np.diff(s.y, axis=0) / np.diff(s.t)[:, None] for s in series]))


def linear(series: list) -> Derivative:
    """dy/dt = A y + B u + c by least squares; the fit's coefficients as ``f.theta`` ((p + m + 1, p))."""
    y, u, dy = _midpoints(series)
    X = np.hstack([y, u, np.ones((len(y), 1))])
    theta, *_ = np.linalg.lstsq(X, dy, rcond=None)

    def f(y_bar, u_k):
        return np.concatenate([y_bar, u_k, [1.0]]) @ theta
    f.theta = theta
    return f


def sindy(series: list, degree: int, threshold: float = 0.1, alpha: float = 0.05) -> Derivative:
    """SINDy with control on standardised y: dz/dt = Xi^T Theta(z, u), z = (y - mean) / std."""
    import pysindy as ps
    y = np.vstack([s.y for s in series])
    mean, std = y.mean(axis=0), np.maximum(y.std(axis=0), 1e-12)
    model = ps.SINDy(feature_library=ps.PolynomialLibrary(degree=degree),
                     optimizer=ps.STLSQ(threshold=threshold, alpha=alpha),
                     differentiation_method=ps.SmoothedFiniteDifference())
    model.fit([(s.y - mean) / std for s in series], t=[s.t for s in series], u=[s.u for s in series])
    powers, xi = model.feature_library.powers_, model.coefficients()    # monomials of (z, u); (p, features)

    def f(y_bar, u_k):
        features = np.prod(np.concatenate([(y_bar - mean) / std, u_k]) ** powers, axis=1)
        return std * (xi @ features)
    f.model = model
    return f


def persistence(series: list) -> Derivative:
    p = series[0].y.shape[1]
    return lambda y_bar, u_k: np.zeros(p)


def fit(series: list, names=NAMES) -> dict[str, Derivative]:
    """Each named baseline fitted on ``series`` (`training_data.Series` with t, u, y)."""
    makers = {'linear': linear, 'sindy_linear': lambda s: sindy(s, 1), 'sindy_quadratic': lambda s: sindy(s, 2),
              'persistence': persistence}
    unknown = set(names) - set(makers)
    if unknown:
        raise ValueError(f'unknown baseline(s) {sorted(unknown)}; known: {", ".join(NAMES)}')
    return {name: makers[name](series) for name in names}
