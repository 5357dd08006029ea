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

the mass advanced by forward Euler at the commands' step (as the simulator advances its air) and the pressure
the root of the first equation, from ambient: a trunk at rest,
where every run the monitor learns from starts (the lags start on the first command held for ever; the air
instead holds what the valves let in, and a trunk switched on has let in nothing). On the demo's trunk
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
        if (c.shape != v.shape or not np.all(np.isfinite(c)) or np.any(c < 0)
                or np.any(v + c * self.params.vacuum_pressure <= 0)):
            raise ValueError(f'air estimate: one compliance >= 0 (m^3/Pa) per chamber that leaves it a volume at '
                             f'the vacuum pressure, got {self.compliance}')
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
        """V(p) = V0 + C p (..., m), m^3, at gauge pressures p (..., m), Pa."""
        return self._V0 + self._C * np.asarray(p, float)

    def mass(self, p) -> np.ndarray:
        """The air mass (..., m), kg, at gauge pressures p (..., m), Pa: (p + p_atm) V(p) / (R T)."""
        p = np.asarray(p, float)
        return (p + self.params.p_atm) * self.chamber_volume(p) / (R_AIR * self.params.temperature)

    def pressure(self, mass) -> np.ndarray:
        """The gauge pressures (m,), Pa, of air masses (m,), kg: the root of C p^2 + (V0 + C p_atm) p
        + p_atm V0 - m R T = 0 (p = m R T / V0 - p_atm for a rigid chamber)."""
        V0, C, pa = self._V0, self._C, self.params.p_atm
        mRT = np.asarray(mass, float) * R_AIR * self.params.temperature
        b = V0 + C * pa
        disc = np.sqrt(b * b - 4.0 * C * (pa * V0 - mRT))
        with np.errstate(invalid='ignore', divide='ignore'):       # C = 0: the rigid chamber's closed form
            return np.where(C > 0, (disc - b) / (2.0 * np.where(C > 0, C, 1.0)), mRT / V0 - pa)

    def start(self) -> np.ndarray:
        """The gauge pressures (m,) of a trunk at rest: ambient (every run the monitor learns from starts there)."""
        return np.zeros(self.m)

    def step(self, p: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The gauge pressures (m,), Pa, after the command u (m,) held for dt s from p (m,): the air mass
        advanced by forward Euler, as the simulator advances its air (module docstring)."""
        p = np.asarray(p, float)
        return self.pressure(self.mass(p) + dt * mass_flow(np.asarray(u, float), p, self.params))

    def run(self, U: np.ndarray, dt: float) -> np.ndarray:
        """The gauge pressures (k, m) along commands U (k, m) on a grid of step dt, from ambient: row k after
        the commands U[:k] acted (as `coverage.lags`)."""
        U = np.asarray(U, float)
        P = np.empty(U.shape)
        P[0] = self.start()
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
