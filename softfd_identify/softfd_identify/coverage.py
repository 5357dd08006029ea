"""Where a constant model can judge: the lattice region its training covered, and the state the commands imply.

Deterministic learning makes W_bar^T S(x) accurate only near the recurrent orbits it was trained on (paper
Section IV-B, eq. 16; [15]); elsewhere the weights of the nodes a state excites never converged. So a model
carries its coverage, learned from the training run:

- **the learning exponent of every lattice node** e_i = Gamma passes sum_k s_i(z_k)^2 dt over the training's
  NN inputs z_k (eq. 7): under the adaptive law (15)/(18) a node's weight error decays about as exp(-e_i)
  (the gradient law's rate Gamma P s_i^2, P = 1, summed over every pass), kept for the nodes with e_i > 0;
- **the coverage at a state** x: the share of the Gaussians' mass at z = (x - x_center) / x_scale that lies
  on nodes whose weights converged, e_i >= ``e_min`` (3: 5 % of the initial error left),

      c(x) = min(1, sum_i s_i(z) min(1, e_i / e_min) / (c_train sum_i s_i(z)))    in [0, 1],

  normalised by the training's own: c_train is the 5th percentile of that share along the training, at the
  states the command-driven predictor (below) gives, as the monitor evaluates it. A 1-D orbit in the 6-D
  lattice leaves most of a point's Gaussian mass on nodes beside the orbit, so the raw share on a trained
  orbit is only 0.3-0.5 for one task (`test_train_cli.py`); c = 1 means "as well covered as the training
  itself", 0.5 "half as well";

- **a command-driven state predictor**, so that a fault cannot hide behind "untrained": the monitor judges
  coverage on the state the commands imply, which no fault of the plant distorts, not on the measured one.
  Each command u_j is passed through first-order lags of time constants ``taus`` (the chambers fill in
  2-3 s), and x is regressed (ridge) on phi = [1, L_tau(u), L_tau(u)^2]: a stable, drift-free estimate of
  the reduced state from the command history alone (it converges in about 3 max(taus) from any start).

- **the commands' history the training saw**: along the training, every ``LAG_EVERY`` samples, the history
  vector h = [L, T du/dt, a]: the lagged commands L (above, units of u), the commands' rate over ``rate_span``
  T = 0.6 s as the two fastest lags give it (T (L_0 - L_1) / (tau_1 - tau_0): two orbits that join without a
  jump differ in the command's rate within a fast lag, in the lags themselves only later), and the chambers'
  air a the pump law gives from the same commands (`softfd_identify.air_estimate`, units of the stall
  pressure: the air remembers a closed valve or a slow leak long after the lags forgot); `command_distance` is the distance from the current h to the nearest of
  them. The reduced state hides the chambers' pressures: the same state reached with another
  command history is another point of the plant's true state space, on which the model was not trained. So a
  sample is judged only where both c(x) and this distance say so. The fastest lag (0.1 s) and the rate leave
  a task's history within a few samples of a change of task, before the model of the task that ended judges
  the new one (docs/fault_detection.md section 10).

`Coverage.fit(trainer, air)` learns all three from a fitted `Trainer`; `judge(x)` gives c;
`CommandState` runs the predictor, the lags and the air estimate live. A model file stores the arrays
(`softfd_identify.model`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softfd_identify.air_estimate import AirEstimate
from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice

TAUS = (0.1, 0.3, 1.0, 3.0)   # s: the predictor's command lags (0.1: a change of task is seen within samples)
LAG_EVERY = 1                 # training samples between the kept histories: every one (the 0.1 s lag moves
                              # 0.1 u of a full step in one 10 ms sample; every 10th left a trained task's own
                              # run beyond 0.1 2.5 % of the time, and never judged for a whole window)
RATE_SPAN = 0.6               # s: the history holds the commands' rate over it: where two orbits join without a
                              # jump, a rate changed by 0.5 u/s moves h beyond 0.05 within 0.2 s (the lags alone:
                              # after 0.4 s); a command a sample late moves it by < 0.005 on the fastest orbit
E_MIN = 3.0                   # learning exponent at which a node counts as trained (exp(-3): 5 % error left)
RIDGE = 1e-6                  # of the predictor's regression, relative to the features' scale
ARRAYS = ('coverage_nodes', 'coverage_excitation', 'coverage_taus', 'coverage_B', 'coverage_settings',
          'coverage_lags')       # and, from model version 4, 'coverage_air' (`AirEstimate.arrays`)


def lags(U: np.ndarray, dt: float, taus) -> np.ndarray:
    """The lagged commands L (k, len(taus), m) along commands U (k, m) on a grid of step dt, from rest on U[0]:
    L[k] after the commands U[:k] acted (exact for commands held over each step)."""
    taus = np.asarray(taus, float)
    a = 1.0 - np.exp(-dt / taus)[:, None]
    L = np.empty((len(U), len(taus), U.shape[1]))
    L[0] = U[0]
    for k in range(1, len(U)):
        L[k] = L[k - 1] + a * (U[k - 1] - L[k - 1])
    return L


def lag_features(L: np.ndarray) -> np.ndarray:
    """phi (..., 1 + 2 L.size) of the lagged commands L (..., len(taus), m)."""
    flat = L.reshape(*L.shape[:-2], -1)
    return np.concatenate([np.ones((*flat.shape[:-1], 1)), flat, flat * flat], axis=-1)


def history_width(taus, m: int, air: AirEstimate | None, rate_span: float) -> int:
    """The length of a history vector h (`history`): len(taus) m lags, m rates with a ``rate_span``, m air."""
    return len(taus) * m + (m if rate_span else 0) + (0 if air is None else air.m)


def history(L: np.ndarray, P: np.ndarray | None, taus, air: AirEstimate | None, rate_span: float) -> np.ndarray:
    """The history vectors h (..., len(taus) m [+ m] [+ m]) of lagged commands L (..., len(taus), m), with a
    ``rate_span`` (s, > 0) the commands' rate the two fastest lags give times it, rate_span (L_0 - L_1) /
    (tau_1 - tau_0) (exact on a ramp, smooth: a command late by a sample moves it by 1 % of the rate's range),
    and with an ``air`` estimate its pressures P (..., m) (module docstring)."""
    parts = [L.reshape(*L.shape[:-2], -1)]
    if rate_span:
        parts.append(rate_span * (L[..., 0, :] - L[..., 1, :]) / (taus[1] - taus[0]))
    if air is not None:
        parts.append(air.features(P))
    return np.concatenate(parts, axis=-1)


class CommandState:
    """The command-driven state predictor, stepped live: lags of u, the regression B (features, r), and with
    an ``air`` estimate the chambers' air from the same commands."""

    def __init__(self, taus, B: np.ndarray, m: int, air: AirEstimate | None = None, rate_span: float = 0.0):
        self.taus, self.B, self.m, self.air = np.asarray(taus, float), np.asarray(B, float), m, air
        self.rate_span = rate_span
        self.L = None
        self.p = None          # the air estimate's gauge pressures (m,), Pa

    def reset(self, u) -> None:
        """Lags at rest on the command u (m,) (held for ever), the air at rest (ambient: `AirEstimate.start`)."""
        self.L = np.tile(np.asarray(u, float), (len(self.taus), 1))
        self.p = None if self.air is None else self.air.start()

    def step(self, u, dt: float) -> None:
        """Advance the lags (exact for a held command) and the air by dt s with u (m,) held."""
        u = np.asarray(u, float)
        if self.L is None:
            self.reset(u)
        a = 1.0 - np.exp(-dt / self.taus)[:, None]
        self.L = self.L + a * (u - self.L)
        if self.air is not None:
            self.p = self.air.step(self.p, u, dt)

    @property
    def x(self) -> np.ndarray:
        """The predicted reduced state (r,)."""
        return lag_features(self.L) @ self.B

    @property
    def h(self) -> np.ndarray:
        """The command history vector (module docstring) that `Coverage.command_distance` measures."""
        return history(self.L, self.p, self.taus, self.air, self.rate_span)

    def run(self, U: np.ndarray, dt: float) -> np.ndarray:
        """Predicted states (k, r) along commands U (k, m) on a grid of step dt, from rest on U[0] (`lags`)."""
        U = np.asarray(U, float)
        L = lags(U, dt, self.taus)
        self.L = L[-1]
        self.p = None if self.air is None else self.air.run(U, dt)[-1]
        return lag_features(L) @ self.B


def fit_predictor(U: list, X: list, dt: float, taus=TAUS) -> np.ndarray:
    """The predictor's regression B (features, r): states X[j] (k_j, r) on the lagged commands of U[j] (k_j, m)
    (grids of step dt, each from rest on its first command), by ridge least squares over the samples at
    least 3 max(taus) into each run (before that the lags have not forgotten their start)."""
    return _regress([lags(np.asarray(u, float), dt, taus) for u in U], X, int(np.ceil(3 * max(taus) / dt)))


def _regress(Ls: list, X: list, settle: int) -> np.ndarray:
    """`fit_predictor` on the lagged commands Ls[j] (k_j, len(taus), m), from sample ``settle`` of each run."""
    Phi = np.vstack([lag_features(L[settle:]) for L in Ls])
    X = np.vstack([x[settle:] for x in X])
    if len(X) < Phi.shape[1]:
        raise ValueError(f'coverage: {len(X)} settled samples for {Phi.shape[1]} features; train on longer runs')
    scale = np.maximum(np.abs(Phi).max(axis=0), 1e-12)
    G = (Phi / scale).T @ (Phi / scale)
    B = np.linalg.solve(G + RIDGE * np.trace(G) / len(G) * np.eye(len(G)), (Phi / scale).T @ X)
    return B / scale[:, None]


@dataclass
class Coverage:
    """A model's coverage (module docstring): ``nodes`` (K,) lattice indices with their learning exponents
    ``excitation`` (K,); the predictor's ``taus`` (s) and ``B`` (features, r); ``e_min``; the lattice ``spec``;
    the basis's ``x_center``, ``x_scale``; the training's command ``histories`` (h, module docstring) and the
    ``air`` estimate they hold (None: lags only, a model file before version 4)."""

    spec: LatticeSpec
    nodes: np.ndarray
    excitation: np.ndarray
    taus: np.ndarray
    B: np.ndarray
    x_center: np.ndarray
    x_scale: np.ndarray
    e_min: float = E_MIN
    histories: np.ndarray | None = None   # (k, len(taus) m [+ m] [+ m]): the training's h (None: not judged)
    c_train: float = 1.0               # the raw share's 5th percentile along the training (the normalisation)
    air: AirEstimate | None = None
    rate_span: float = 0.0             # s: h holds the commands' rate times it (0: not, a file before version 4)

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, np.int64)
        self.excitation = np.asarray(self.excitation, float)
        self.taus, self.B = np.asarray(self.taus, float), np.asarray(self.B, float)
        if (self.nodes.shape != self.excitation.shape or np.any(self.excitation < 0) or not self.e_min > 0
                or not 0 < self.c_train <= 1 or self.rate_span < 0 or (self.rate_span and len(self.taus) < 2)):
            raise ValueError('coverage: nodes and excitation must match, excitation >= 0, e_min > 0, '
                             '0 < c_train <= 1, rate_span >= 0 (> 0 needs two lags)')
        self._lattice = RBFLattice(self.spec)
        self._trained = np.zeros(self.spec.n_nodes, np.float32)     # min(1, e_i / e_min), dense
        self._trained[self.nodes] = np.minimum(1.0, self.excitation / self.e_min)
        self._tree = None
        if self.histories is not None:
            from scipy.spatial import cKDTree
            self.histories = np.asarray(self.histories, float).reshape(len(self.histories), -1)
            width = history_width(self.taus, self.m, self.air, self.rate_span)
            if self.histories.shape[1] != width:
                raise ValueError(f'coverage: histories of {self.histories.shape[1]} numbers, the lags, rate and '
                                 f'air need {width}')
            self._tree = cKDTree(self.histories)

    @property
    def m(self) -> int:
        return (self.B.shape[0] - 1) // (2 * len(self.taus))

    @classmethod
    def fit(cls, trainer, air: AirEstimate | None = None, taus=TAUS, e_min: float = E_MIN,
            rate_span: float = RATE_SPAN) -> 'Coverage':
        """From a fitted `Trainer`: the learning exponents along the series it trained on (after its skip), the
        predictor and the kept command histories (the lags, the commands' rate times ``rate_span`` s and, with
        ``air``, its estimate) along the records as they were recorded (from their start, where the lags and the
        air start at rest: the samples from 3 max(taus) on)."""
        if trainer.identifier is None:
            raise RuntimeError('fit the trainer first')
        basis, spec = trainer.basis, trainer.config.lattice
        lattice, dt = RBFLattice(spec), trainer.config.identifier.dt
        rate = trainer.config.identifier.gamma * trainer.config.passes * dt       # Gamma passes dt
        excitation = np.zeros(spec.n_nodes)
        for x in trainer.inputs:                          # the NN input along the series trained on
            for zk in basis.to_lattice(x):
                idx, sk = lattice.active(zk)
                excitation[idx] += rate * sk * sk
        settle = int(np.ceil(3 * max(taus) / dt))
        Ls = [lags(s.u, dt, taus) for s in trainer.recorded]
        B = _regress(Ls, [trainer.nn_input(s) for s in trainer.recorded], settle)
        Ps = [None if air is None else air.run(s.u, dt) for s in trainer.recorded]
        kept = np.vstack([history(L, P, taus, air, rate_span)[settle::LAG_EVERY] for L, P in zip(Ls, Ps)])
        nodes = np.flatnonzero(excitation)
        coverage = cls(spec, nodes, excitation[nodes], taus, B, basis.x_center, basis.x_scale, e_min, kept,
                       air=air, rate_span=rate_span)
        raw = [coverage.share(x) for L in Ls for x in lag_features(L[settle::LAG_EVERY]) @ B]
        coverage.c_train = float(np.clip(np.percentile(raw, 5), 1e-6, 1.0)) if raw else 1.0
        return coverage

    def share(self, x) -> float:
        """The share of the Gaussians' mass at the state x (r,) on trained nodes, in [0, 1]."""
        z = (np.asarray(x, float) - self.x_center) / self.x_scale
        if not np.all(np.isfinite(z)):
            return 0.0
        idx, s = self._lattice.active(z)
        total = s.sum()
        return 0.0 if total <= 0 else float(s @ self._trained[idx] / total)

    def judge(self, x) -> float:
        """c(x) in [0, 1]: the share at x relative to the training's own (module docstring)."""
        return min(1.0, self.share(x) / self.c_train)

    def command_distance(self, h) -> float:
        """The distance from the command history h (`CommandState.h`) to the nearest the training saw (0 if
        the coverage keeps none)."""
        if self._tree is None:
            return 0.0
        return float(self._tree.query(np.asarray(h, float).reshape(-1))[0])

    def predictor(self) -> CommandState:
        return CommandState(self.taus, self.B, self.m, self.air, self.rate_span)

    # --- the model file's arrays ---------------------------------------------------------------------------------
    def arrays(self) -> dict:
        return {'coverage_nodes': self.nodes, 'coverage_excitation': self.excitation.astype(np.float32),
                'coverage_taus': self.taus, 'coverage_B': self.B, 'coverage_settings': np.array([self.e_min, self.c_train, self.rate_span]),
                'coverage_lags': (np.zeros((0, history_width(self.taus, self.m, self.air, self.rate_span)))
                                  if self.histories is None else self.histories).astype(np.float32),
                **({} if self.air is None else {'coverage_air': self.air.arrays()})}

    @classmethod
    def from_arrays(cls, arrays: dict, spec: LatticeSpec, x_center, x_scale) -> 'Coverage | None':
        """From a model file's arrays (None if it has none); ValueError if they do not fit."""
        if not any(name in arrays for name in ARRAYS):
            return None
        missing = [name for name in ARRAYS if name not in arrays]
        if missing:
            raise ValueError(f'coverage arrays incomplete: {", ".join(missing)} missing')
        nodes, taus, B = arrays['coverage_nodes'], arrays['coverage_taus'], arrays['coverage_B']
        kept, settings = arrays['coverage_lags'], arrays['coverage_settings']
        air = AirEstimate.from_arrays(arrays['coverage_air']) if 'coverage_air' in arrays else None
        rate_span = float(settings[2]) if settings.shape == (3,) else 0.0
        m = (B.shape[0] - 1) // (2 * len(taus)) if B.ndim == 2 and len(taus) else 0
        width = history_width(taus, m, air, rate_span)
        r = len(x_center)
        if (nodes.ndim != 1 or (len(nodes) and not 0 <= nodes.min() <= nodes.max() < spec.n_nodes)
                or taus.ndim != 1 or not len(taus) or np.any(taus <= 0) or B.ndim != 2 or B.shape[1] != r
                or (B.shape[0] - 1) % (2 * len(taus)) or kept.ndim != 2 or kept.shape[1] != width or rate_span < 0
                or arrays['coverage_settings'].shape not in ((2,), (3,))):
            raise ValueError('coverage arrays do not fit the lattice and the basis')
        return cls(spec, nodes, arrays['coverage_excitation'], taus, B, x_center, x_scale,
                   float(arrays['coverage_settings'][0]), kept if len(kept) else None,
                   float(arrays['coverage_settings'][1]), air, rate_span)
