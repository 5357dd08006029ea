"""The chambers' air from the commands alone: the pump law of eq. (9) at the chambers' rest volumes.

The reduced state r = 6 of the end effector does not hold the chambers' air, and the air remembers what the
commands did long after first-order lags of them (`softfd_identify.coverage`, time constants up to 3 s) have
forgotten it: a valve in its dead band (|u| < ``dead_band``) holds the air whatever it is, a pump at low duty
fills slowly and never empties, and air leaves a chamber held positive only through the leak
(p_atm G_leak / V ~ 0.05 /s on the demo's trunk: a 20 s time constant). A held pose reached after an inflating
task is another state of the plant than the same command held from rest, and a model trained on the one does
not judge the other.

So the command history a monitor compares with its training's holds, beside the lags, the gauge pressures the
pump law (`softfd_sim.pneumatics.mass_flow`, isothermal ideal gas) gives from the same commands with each
chamber's volume held at its rest value V_i:

    dp_i/dt = (R T / V_i) mdot_i(u_i, p_i),

by forward Euler at the commands' step (as the simulator integrates its air), from the pressures the first
command held for ever settles at (`AirEstimate.held`: from rest on it, as the lags start). This is not the
chambers' pressure: the volumes change up to 2x as the trunk bends, and bench/pressure_oracle.py measures the difference
(48 % of the pressures' rms). It is a deterministic function of the command history that keeps what the air
keeps: the same history gives the same estimate, and a different one (a hold after an inflating task) another.
It never sees the plant, so no fault of the plant changes it. The monitor compares the pressures in units of
the stall pressure (`features`: 0 ambient, ~1 fully inflated), as the lags in units of u.

The parameters are the pumps' datasheet values and the chambers' rest volume (`config/air.yaml`: the demo
plant's, which test_air_estimate holds equal to the simulator's); a model file keeps them (`arrays`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from softfd_identify.config_files import shipped_config
from softfd_sim.input_program import load_yaml
from softfd_sim.pneumatics import R_AIR, PneumaticParams, mass_flow

PARAMS = tuple(f.name for f in fields(PneumaticParams))    # the order `arrays` writes them in


@dataclass(frozen=True)
class AirEstimate:
    """The command-driven chamber pressures (module docstring): the pumps' ``params`` and each chamber's rest
    ``volume`` (m,), m^3."""

    params: PneumaticParams
    volume: tuple

    def __post_init__(self):
        v = np.asarray(self.volume, float)
        if v.ndim != 1 or not len(v) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f'air estimate: the chambers\' rest volumes must be numbers > 0 (m^3), got {self.volume}')
        object.__setattr__(self, 'volume', tuple(float(x) for x in v))

    @property
    def m(self) -> int:
        return len(self.volume)

    def held(self, u) -> np.ndarray:
        """The gauge pressures (m,), Pa, the command u (m,) held for ever settles at, where the pump's flow
        equals the leak: p = u Q / (u Q / p_stall + G) inflating, -|u| Q / (|u| Q / |p_vac| + G) deflating, and 0
        with the valve closed (the leak empties it)."""
        u, a = np.clip(np.asarray(u, float), -1.0, 1.0), self.params
        flow, leak = np.abs(u) * a.free_flow, a.leak_conductance
        return np.where(u > a.dead_band, flow / (flow / a.stall_pressure + leak),
                        np.where(u < -a.dead_band, -flow / (flow / -a.vacuum_pressure + leak), 0.0))

    def step(self, p: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The gauge pressures (m,), Pa, after the command u (m,) held for dt s from p (m,)."""
        rate = R_AIR * self.params.temperature / np.asarray(self.volume)
        return p + dt * rate * mass_flow(np.asarray(u, float), p, self.params)

    def run(self, U: np.ndarray, dt: float) -> np.ndarray:
        """The gauge pressures (k, m) along commands U (k, m) on a grid of step dt, from rest on U[0] (`held`):
        row k after the commands U[:k] acted (as `coverage.lags`)."""
        U = np.asarray(U, float)
        P = np.empty(U.shape)
        P[0] = self.held(U[0])
        for k in range(1, len(U)):
            P[k] = self.step(P[k - 1], U[k - 1], dt)
        return P

    def features(self, p) -> np.ndarray:
        """The pressures p (..., m) in units of the stall pressure, as the monitor compares them."""
        return np.asarray(p, float) / self.params.stall_pressure

    # --- files ----------------------------------------------------------------------------------------------------
    def arrays(self) -> np.ndarray:
        """(len(PARAMS) + m,) the parameters in PARAMS' order, then the volumes: a model file's ``coverage_air``."""
        return np.array([getattr(self.params, name) for name in PARAMS] + list(self.volume))

    @classmethod
    def from_arrays(cls, a: np.ndarray) -> 'AirEstimate':
        a = np.asarray(a, float)
        if a.ndim != 1 or len(a) <= len(PARAMS):
            raise ValueError(f'air estimate: need {len(PARAMS)} parameters and the volumes, got shape {a.shape}')
        return cls(PneumaticParams(**dict(zip(PARAMS, a[:len(PARAMS)].tolist()))), tuple(a[len(PARAMS):]))

    @classmethod
    def from_yaml(cls, path) -> 'AirEstimate':
        """From a YAML file's ``air:`` mapping: ``chamber_volume`` (m^3, one number or one per chamber),
        ``chambers`` (with one volume) and any PneumaticParams field (the rest keep their defaults)."""
        doc = load_yaml(path)
        air = doc.get('air') if isinstance(doc, dict) else None
        if not isinstance(air, dict):
            raise ValueError(f'{path}: an "air:" mapping is needed')
        air = dict(air)
        unknown = sorted(set(air) - set(PARAMS) - {'chamber_volume', 'chambers'})
        if unknown:
            raise ValueError(f'{path}: unknown key(s) {", ".join(unknown)}')
        volume = air.pop('chamber_volume', None)
        chambers = air.pop('chambers', 3)
        if volume is None:
            raise ValueError(f'{path}: air.chamber_volume (m^3) is needed')
        volume = np.broadcast_to(np.asarray(volume, float), (chambers,) if np.ndim(volume) == 0 else np.shape(volume))
        try:
            return cls(PneumaticParams(**{k: float(v) for k, v in air.items()}), tuple(volume))
        except (TypeError, ValueError) as exc:
            raise ValueError(f'{path}: {exc}') from None


def default_air_path() -> str:
    """The shipped air parameters, softfd_identify's ``config/air.yaml`` (the demo plant's)."""
    return shipped_config('air.yaml')
