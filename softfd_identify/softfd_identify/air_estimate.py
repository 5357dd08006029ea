"""The chambers' air from the commands alone: the pump law of eq. (9) on compliant chambers.

The reduced state r = 6 of the end effector does not hold the chambers' air, and the air remembers what the
commands did long after first-order lags of them (`softfd_identify.coverage`, time constants up to 3 s) have
forgotten it: a valve in its dead band (|u| < ``dead_band``) holds the air whatever it is, a pump at low duty
fills slowly and never empties, a pressurised chamber holds twice its rest volume of air at twice the
density, and where the vacuum pump's flow saturates (above |p_vac|) the pressure has no restoring force but
the inflating pump's slope. A task run after an inflating one is another state of the plant than the same
task from rest for tens of seconds, and a model trained on the one does not judge the other.

So the command history a monitor compares with its training's holds, beside the lags, the gauge pressures the
pump law (`softfd_sim.pneumatics.mass_flow`, isothermal ideal gas) gives from the same commands, each chamber
a compliant volume V_i(p) = V0_i + C_i p (C_i from its volume at rest and fully inflated):

    m_i = (p_i + p_atm) V_i(p_i) / (R T),    dm_i/dt = mdot_i(u_i, p_i),
    so  dp_i/dt = R T mdot_i(u_i, p_i) / (V_i(p_i) + (p_i + p_atm) C_i),

by forward Euler at the commands' step (as the simulator integrates its air), from the pressures the first
command held for ever settles at (`AirEstimate.held`: from rest on it, as the lags start). On the demo's trunk
the air's capacity at full inflation is six times its rest volume's (67 ml at 51 kPa against 30 ml at rest,
and the compression): the estimate at the rest volume alone drained six times too fast and was not kept. This
is not the chambers' pressure (the volumes follow the trunk's bending, not the pressure alone), but a
deterministic function of the command history that keeps what the air keeps: the same history gives the same
estimate, and a different one (a task after an inflating one) another. It never sees the plant, so no fault of
the plant changes it. The monitor compares the pressures in units of the stall pressure (`features`: 0
ambient, ~1 fully inflated), as the lags in units of u.

The parameters are the pumps' datasheet values and each chamber's volume at rest and fully inflated
(`config/air.yaml`: the demo plant's, which test_air_estimate holds equal to the simulator's); a model file
keeps them (`arrays`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from softfd_identify.config_files import shipped_config
from softfd_sim.input_program import load_yaml
from softfd_sim.pneumatics import R_AIR, PneumaticParams, full_inflation_pressure, mass_flow

PARAMS = tuple(f.name for f in fields(PneumaticParams))    # the order `arrays` writes them in


@dataclass(frozen=True)
class AirEstimate:
    """The command-driven chamber pressures (module docstring): the pumps' ``params``, each chamber's rest
    ``volume`` (m,), m^3, and its ``compliance`` (m,), m^3/Pa (dV/dp: its growth from rest to full inflation
    over the full-inflation pressure)."""

    params: PneumaticParams
    volume: tuple
    compliance: tuple

    def __post_init__(self):
        v, c = np.asarray(self.volume, float), np.asarray(self.compliance, float)
        if v.ndim != 1 or not len(v) or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(f'air estimate: the chambers\' rest volumes must be numbers > 0 (m^3), got {self.volume}')
        if c.shape != v.shape or not np.all(np.isfinite(c)) or np.any(c < 0):
            raise ValueError(f'air estimate: one compliance >= 0 (m^3/Pa) per chamber, got {self.compliance}')
        object.__setattr__(self, 'volume', tuple(float(x) for x in v))
        object.__setattr__(self, 'compliance', tuple(float(x) for x in c))
        object.__setattr__(self, '_V0', v)
        object.__setattr__(self, '_C', c)

    @classmethod
    def from_volumes(cls, params: PneumaticParams, rest, full) -> 'AirEstimate':
        """From each chamber's volume at rest and at the full-inflation pressure
        (`softfd_sim.pneumatics.full_inflation_pressure`, the pump at full duty against the leak), m^3."""
        rest, full = np.asarray(rest, float), np.asarray(full, float)
        if rest.shape != full.shape or np.any(full < rest):
            raise ValueError(f'air estimate: a chamber fully inflated holds at least its rest volume, got rest '
                             f'{rest.tolist()}, full {full.tolist()} m^3')
        return cls(params, tuple(rest), tuple((full - rest) / full_inflation_pressure(params)))

    @property
    def m(self) -> int:
        return len(self.volume)

    def chamber_volume(self, p) -> np.ndarray:
        """V(p) = V0 + C p (..., m), m^3, at gauge pressures p (..., m), Pa (at least a tenth of V0)."""
        return np.maximum(self._V0 + self._C * np.asarray(p, float), 0.1 * self._V0)

    def held(self, u) -> np.ndarray:
        """The gauge pressures (m,), Pa, the command u (m,) held for ever settles at, where the pump's flow
        equals the leak: p = u Q / (u Q / p_stall + G) inflating, -|u| Q / (|u| Q / |p_vac| + G) deflating, and 0
        with the valve closed (the leak empties it)."""
        u, a = np.clip(np.asarray(u, float), -1.0, 1.0), self.params
        flow, leak = np.abs(u) * a.free_flow, a.leak_conductance
        return np.where(u > a.dead_band, flow / (flow / a.stall_pressure + leak),
                        np.where(u < -a.dead_band, -flow / (flow / -a.vacuum_pressure + leak), 0.0))

    def step(self, p: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The gauge pressures (m,), Pa, after the command u (m,) held for dt s from p (m,) (module docstring)."""
        p = np.asarray(p, float)
        capacity = self.chamber_volume(p) + (p + self.params.p_atm) * self._C       # R T dm/dp, m^3
        return p + dt * R_AIR * self.params.temperature * mass_flow(np.asarray(u, float), p, self.params) / capacity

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
        """(len(PARAMS) + 2 m,) the parameters in PARAMS' order, the rest volumes, the compliances: a model
        file's ``coverage_air``."""
        return np.array([getattr(self.params, name) for name in PARAMS] + list(self.volume) + list(self.compliance))

    @classmethod
    def from_arrays(cls, a: np.ndarray) -> 'AirEstimate':
        a = np.asarray(a, float)
        n = len(PARAMS)
        if a.ndim != 1 or len(a) <= n or (len(a) - n) % 2:
            raise ValueError(f'air estimate: need {n} parameters, the volumes and the compliances, got shape {a.shape}')
        m = (len(a) - n) // 2
        return cls(PneumaticParams(**dict(zip(PARAMS, a[:n].tolist()))), tuple(a[n:n + m]), tuple(a[n + m:]))

    @classmethod
    def from_yaml(cls, path) -> 'AirEstimate':
        """From a YAML file's ``air:`` mapping: ``rest_volume`` and ``full_volume`` (m^3: each chamber at rest
        and fully inflated, one number or one per chamber), ``chambers`` (with one number) and any
        PneumaticParams field (the rest keep their defaults)."""
        doc = load_yaml(path)
        air = doc.get('air') if isinstance(doc, dict) else None
        if not isinstance(air, dict):
            raise ValueError(f'{path}: an "air:" mapping is needed')
        air = dict(air)
        unknown = sorted(set(air) - set(PARAMS) - {'rest_volume', 'full_volume', 'chambers'})
        if unknown:
            raise ValueError(f'{path}: unknown key(s) {", ".join(unknown)}')
        volumes = [air.pop(key, None) for key in ('rest_volume', 'full_volume')]
        chambers = air.pop('chambers', 3)
        if any(v is None for v in volumes):
            raise ValueError(f'{path}: air.rest_volume and air.full_volume (m^3) are needed')
        try:
            rest, full = (np.broadcast_to(np.asarray(v, float), (chambers,) if np.ndim(v) == 0 else np.shape(v))
                          for v in volumes)
            return cls.from_volumes(PneumaticParams(**{k: float(v) for k, v in air.items()}), rest, full)
        except (TypeError, ValueError) as exc:
            raise ValueError(f'{path}: {exc}') from None


def default_air_path() -> str:
    """The shipped air parameters, softfd_identify's ``config/air.yaml`` (the demo plant's)."""
    return shipped_config('air.yaml')
