"""A known 2-D system with input for learning tests: the Van der Pol oscillator driven through g(x).

    x1' = x2,   x2' = -x1 + mu (1 - x1^2) x2 + g2(x) u,   g2(x) = 1 + 0.3 tanh(x1),   mu = 1,

u = 1.0 sin(w t), w = 2.1 sqrt(2) (incommensurate with the limit cycle), so
the orbit is recurrent and at each point of it u takes many values: f and g
are both identifiable along it (Wang and Hill, Deterministic Learning, Ch. 3).
x = [position; velocity], so a 1 + 1 mode `PODBasis` with C_r = I describes it.
"""

import numpy as np

from softfd_identify.pod import PODBasis
from softfd_identify.training_data import Series

W = 2.1 * np.sqrt(2.0)


def f(x):
    x = np.asarray(x)
    return np.stack([x[..., 1], -x[..., 0] + (1 - x[..., 0] ** 2) * x[..., 1]], axis=-1)


def g(x):
    x = np.asarray(x)
    return np.stack([np.zeros_like(x[..., 0]), 1.0 + 0.3 * np.tanh(x[..., 0])], axis=-1)[..., None]


def simulate(duration, x0=(2.0, 0.0), dt=0.01, amplitude=1.0, t0=0.0) -> Series:
    """RK4 with u held over each step (as the identifier sees it)."""
    n = int(round(duration / dt))
    t = t0 + dt * np.arange(n)
    u = amplitude * np.sin(W * t)[:, None]
    x = np.empty((n, 2))
    x[0] = x0
    for k in range(n - 1):
        rhs = lambda z: f(z) + g(z)[:, 0] * u[k, 0]
        k1 = rhs(x[k])
        k2 = rhs(x[k] + dt / 2 * k1)
        k3 = rhs(x[k] + dt / 2 * k2)
        k4 = rhs(x[k] + dt * k3)
        x[k + 1] = x[k] + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return Series(t, u, x.copy(), x, 'van der pol')


def basis(x: np.ndarray) -> PODBasis:
    """Identity 'basis' with the lattice scaling of the range of x (margin 10 %)."""
    one = np.ones((1, 1))
    return PODBasis(one, one, np.zeros(1), np.eye(2), np.zeros(2), np.ones(1), np.ones(1), np.zeros(2),
                    np.abs(x).max(axis=0) * 1.1)
