"""Chamber air, pumps, valves and leakage: the actuator model H(q)^T u of eq. (9).

Each segment's chamber holds an air mass m_i (kg) in the volume V_i(q) that
its deforming inner surface encloses. The air is an ideal gas at constant
temperature (pumping is slow against heat exchange through the silicone
walls: isothermal), so its absolute pressure is

    p_i = m_i R_air T / V_i(q),          gauge pressure  p_g,i = p_i - p_atm.

The signed command u_i in [-1, 1] drives the segment's two pumps through its
valve (ARCHITECTURE.md): u_i > 0 runs the pressurising pump at duty u_i,
u_i < 0 the depressurising (vacuum) pump at duty -u_i, and |u_i| below the
dead band closes the valve and holds the air. A small DC diaphragm pump has
a linear pump curve, flow falling from its free flow Q_max to zero at its
stall pressure rise, both proportional to the supply voltage (speed and
torque of a DC motor scale with it): with the supply factor k (1 nominal),

    inflate:  dm/dt = +u  k rho_atm Q_max clip(1 - p_g / (k p_stall), 0, 1)
    deflate:  dm/dt = -|u| k rho_atm Q_max clip(1 + p_g / (k |p_vac|), 0, 2)

(the vacuum pump's rise is p_atm - p_i = -p_g; a pressurised inlet helps it,
bounded at twice its free flow). A leak through the valve seat and fittings
flows always, dm/dt = -rho_atm G_leak p_g. A blocked tube scales every flow
of its chamber by (1 - blocked fraction). The mass is integrated with
forward Euler at the mechanical step; its time constant (V / Q_max, about a
second) is two orders above dt = 10 ms.

The gas pushes the chamber walls with the follower load p_g,i times the
area-weighted normals of the current surface (as SoftRobots'
SurfacePressureConstraint): `ChamberSurfaces.forces`. That force is p_g,i dV_i/dx (the volume's gradient,
`ChamberSurfaces.volume_gradients`), so a solver may take the pressure at the step's end instead of its
start, p_i(V_i(x_1)), with the air's stiffness (m_i R T / V_i^2) dV_i/dx dV_i/dx^T in its Newton matrix and
the gas's energy sum_i (p_atm V_i - m_i R T ln V_i) in its potential (the reduced trunk does,
`softfd_sim.reduced_trunk`). Taken at the step's start the coupling is explicit: where a chamber's wall is
soft against its air (the converged trunk's walls under vacuum, which buckle) the pressure then alternates
from step to step (session 21: +-10 kPa, the tip's velocity +-0.07 m/s at 50 Hz).

Units: Pa, m^3, kg, s, N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse as sp

R_AIR = 287.05   # specific gas constant of dry air, J/(kg K)


@dataclass(frozen=True)
class PneumaticParams:
    """Pump, valve and air parameters (defaults: a 12 V mini diaphragm pump set, 20 degC)."""

    p_atm: float = 101325.0         # ambient pressure, Pa
    temperature: float = 293.15     # K
    free_flow: float = 3.3e-5       # Q_max, pump free flow at ambient conditions, m^3/s (2 L/min)
    stall_pressure: float = 1.0e5   # p_stall, inflate pump's maximum gauge pressure, Pa
    vacuum_pressure: float = -5.0e4  # p_vac, deflate pump's minimum gauge pressure, Pa
    leak_conductance: float = 1.5e-11  # G_leak, volumetric leak per gauge Pa, m^3/(s Pa)
    dead_band: float = 1e-3         # |u| below this closes the valve (hold)

    def __post_init__(self):
        if not (self.p_atm > 0 and self.temperature > 0 and self.free_flow > 0
                and self.stall_pressure > 0 and self.vacuum_pressure < 0
                and self.leak_conductance >= 0 and 0 <= self.dead_band < 1):
            raise ValueError(f'invalid pneumatic parameters: {self}')

    @property
    def rho_atm(self) -> float:
        """Air density at ambient conditions, kg/m^3."""
        return self.p_atm / (R_AIR * self.temperature)


class ChamberSurfaces:
    """The three chambers' inner surfaces: their enclosed volumes and the pressure loads on them.

    Parameters
    ----------
    faces : list of C (F_i, 3) node-index arrays (the trunk's three chambers), normals pointing into the chamber.
    n_nodes : number of mesh nodes N.
    """

    def __init__(self, faces: list, n_nodes: int):
        self.faces = np.concatenate(faces)
        self.n_chambers = len(faces)
        self.owner = np.repeat(np.arange(len(faces)), [len(f) for f in faces])
        n_faces = len(self.faces)
        self._starts = np.concatenate([[0], np.cumsum([len(f) for f in faces])[:-1]])   # each chamber's first face
        # (N, F): a third of each face's load goes to each of its nodes
        self._scatter = sp.csr_matrix((np.full(3 * n_faces, 1.0 / 3.0),
                                       (self.faces.T.ravel(), np.tile(np.arange(n_faces), 3))),
                                      shape=(n_nodes, n_faces))

    def _area_vectors(self, x):
        a, b, c = x[self.faces[:, 0]], x[self.faces[:, 1]], x[self.faces[:, 2]]
        return a, 0.5 * np.cross(b - a, c - a)

    def volumes(self, x: np.ndarray) -> np.ndarray:
        """(C,) volumes enclosed by the chamber surfaces at node positions x (N, 3), m^3.

        Divergence theorem over the closed surface; normals point into the
        chamber, hence the sign: V = -(1/3) sum_faces a . (area vector).
        """
        return self.volumes_and_areas(x)[0]

    def forces(self, x: np.ndarray, gauge: np.ndarray) -> np.ndarray:
        """Node forces (N, 3), N, of gauge pressures (3,) Pa on the surfaces (follower load)."""
        return self.forces_from_areas(self._area_vectors(x)[1], gauge)

    def volumes_and_areas(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`volumes` and the face area vectors (F, 3), computed once for both uses in a step."""
        a, area = self._area_vectors(x)
        return -np.bincount(self.owner, np.einsum('ij,ij->i', a, area), minlength=self.n_chambers) / 3.0, area

    def volume_gradients(self, area: np.ndarray) -> np.ndarray:
        """dV_i/dx (C, N, 3), m^2, from the face area vectors (F, 3): a third of each adjacent face's area
        vector, pointing out of the chamber (exact for a closed triangulated surface). The pressure force
        of gauge pressures p is sum_i p_i dV_i/dx, `forces_from_areas`."""
        return np.stack([self._scatter @ (-area * (self.owner == i)[:, None]) for i in range(self.n_chambers)])

    def forces_from_areas(self, area: np.ndarray, gauge: np.ndarray) -> np.ndarray:
        """`forces` from precomputed face area vectors (F, 3)."""
        # the area vector points into the chamber; the gas pushes the wall the other way
        return self._scatter @ (-np.asarray(gauge)[self.owner, None] * area)


def mass_flow(u: np.ndarray, gauge: np.ndarray, params: PneumaticParams,
              supply: float = 1.0, blocked: np.ndarray | None = None) -> np.ndarray:
    """Air mass flow into each chamber (3,), kg/s.

    Parameters
    ----------
    u : (3,) commands in [-1, 1] (clipped).
    gauge : (3,) chamber gauge pressures, Pa.
    supply : pump supply voltage factor k (1 nominal; 1.5 = +50 %).
    blocked : (3,) blocked fraction of each tube in [0, 1] (None: all open).
    """
    u, gauge = np.asarray(u, float), np.asarray(gauge, float)
    blocked = np.zeros(gauge.shape) if blocked is None else np.asarray(blocked, float)
    if not (gauge.ndim == 1 and u.shape == gauge.shape == blocked.shape):
        raise ValueError(f'mass_flow needs u, gauge and blocked of one length, got shapes {u.shape}, '
                         f'{gauge.shape}, {blocked.shape}')
    flow = np.empty(len(gauge))
    _mass_flow(u, gauge, supply * params.rho_atm * params.free_flow, params.rho_atm * params.leak_conductance,
               supply * params.stall_pressure, supply * -params.vacuum_pressure, params.dead_band, blocked, flow)
    return flow


@numba.njit(cache=True, nogil=True)
def _mass_flow(u, gauge, q, leak, stall, vacuum, band, blocked, flow):
    """`mass_flow`'s law (compiled: every step of a simulator calls it, and in Python it cost 12 us of a
    200 us reduced step): q = k rho_atm Q_max, leak = rho_atm G_leak, stall = k p_stall, vacuum = k |p_vac|."""
    for i in range(gauge.shape[0]):
        ui, p = min(max(u[i], -1.0), 1.0), gauge[i]
        if ui > band:
            f = ui * q * min(max(1.0 - p / stall, 0.0), 1.0)
        elif ui < -band:
            f = ui * q * min(max(1.0 + p / vacuum, 0.0), 2.0)
        else:
            f = 0.0
        flow[i] = (f - leak * p) * (1.0 - min(max(blocked[i], 0.0), 1.0))


def full_inflation_pressure(params: PneumaticParams, supply: float = 1.0) -> float:
    """The gauge pressure (Pa) a chamber settles at with its pump at full duty: the pump's flow
    k Q_max (1 - p / (k p_stall)) equal to the leak G_leak p, so p = k p_stall / (1 + G_leak p_stall / Q_max)."""
    return supply * params.stall_pressure / (1.0 + params.leak_conductance * params.stall_pressure / params.free_flow)


def gauge_pressure(mass: np.ndarray, volume: np.ndarray, params: PneumaticParams) -> np.ndarray:
    """Gauge pressures (3,), Pa, of air masses (kg) in volumes (m^3), isothermal ideal gas."""
    return mass * R_AIR * params.temperature / volume - params.p_atm


def ambient_mass(volume: np.ndarray, params: PneumaticParams) -> np.ndarray:
    """Air mass (kg) that fills ``volume`` at ambient pressure (the chambers at rest)."""
    return params.rho_atm * np.asarray(volume, float)
