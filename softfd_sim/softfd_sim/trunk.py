"""The soft-trunk FEM model (paper eqs. 9-10) and its time stepping.

M(q) v' = P(q) - F(q, v) + H(q)^T u, with
- M: lumped mass matrix of the tetrahedral mesh (rho V_e / 4 per node);
- F: elastic forces (`softfd_sim.elasticity`; the law `MaterialParams.law`:
  corotational linear, the default, or hyperelastic Yeoh, `softfd_sim.materials`;
  the chambers' hoop rings, `softfd_sim.rings`) and Rayleigh damping (`softfd_sim.implicit_euler`;
  `softfd_sim.reduced_trunk.ReducedTrunk` is this trunk stepped by its hyper-reduced model);
- P: gravity (-z, REP 103) and the restraint of a stuck segment
  (`softfd_sim.faults`);
- H(q)^T u: the chamber pressures on the deforming chamber walls, the
  pressures following the air the pumps move (`softfd_sim.pneumatics`).

The output y = C x (eq. 10) is the end-effector point, the centroid of the
cap's top surface, with its velocity: a fixed linear selection of nodes, as
in the paper. The five mocap markers sit on posts on the cap; their
positions follow the cap's rigid pose (a least-squares fit of its top nodes).

Two plants (`PLANTS`, `plant(name)`): ``prototype`` (`prototype_plant`: Yeoh silicone, ringed chambers, the
prototype's stroke of tens of millimetres), which fem_sim, the scenario files and the demo run by default,
and ``legacy``, the parameter classes' own defaults below (the 7 mm plant of sessions 1-7, which most unit
tests use: its physics is linear and its steps cheap).

Legacy defaults (documented in softfd_sim/README.md with their sources):
silicone E = 500 kPa, nu = 0.40, rho = 1070 kg/m^3 (SOFA soft-robot scenes
use E 450-600 kPa, nu 0.3-0.45). Linear tetrahedra lock volumetrically as
nu approaches 0.5: at nu = 0.45 the 1k-node mesh bends 13 % less than the
9k-node mesh, at nu = 0.40 8 % less (BENCHMARKS.md), so 0.40, inside SOFA's
range, keeps the real-time mesh meaningful; the cap a stiff plastic, E = 50 MPa (100x
the silicone: rigid for this model while keeping the matrix well
conditioned), rho = 1240 kg/m^3 (PLA); Rayleigh alpha = 0.1 1/s,
beta = 0.01 s; g = 9.81 m/s^2; dt = 10 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softfd_sim.elasticity import Elasticity
from softfd_sim.elements import lumped_masses
from softfd_sim.materials import CorotationalLinear, Material, Yeoh, bulk_modulus
from softfd_sim.faults import STUCK_STIFFNESS, Fault, FaultSchedule, FaultType
from softfd_sim.implicit_euler import ImplicitEuler, static_equilibrium
from softfd_sim.mesh import MATERIAL_CAP, TetMesh, build_trunk_mesh, hoop_edges, nearest_axis
from softfd_sim.pneumatics import (R_AIR, ChamberSurfaces, PneumaticParams, ambient_mass,
                                   gauge_pressure, mass_flow)
from softfd_sim.rigid import kabsch
from softfd_sim.rings import Rings

# Marker positions in the cap frame (origin: centre of the cap's top face, z up), m: five
# reflective balls on 12 mm posts, placed asymmetrically so a mocap system can label them.
DEFAULT_MARKERS = np.array([
    [0.024, 0.000, 0.012],
    [0.006, 0.023, 0.012],
    [-0.019, 0.012, 0.012],
    [-0.015, -0.019, 0.012],
    [0.011, -0.024, 0.012],
])


# Ecoflex 00-30, Yeoh fit of Steck, Qu, Kordmahale, Tschopp, Yang, Zahid, "Mechanical responses of
# Ecoflex silicone rubber: compressible and incompressible behaviors", J. Appl. Polym. Sci. 135 (2019)
# 47025: C_10, C_20, C_30 in Pa (softfd_sim/README.md: how the values were found, and the alternatives)
ECOFLEX_00_30 = (17.0e3, -0.2e3, 0.023e3)


@dataclass(frozen=True)
class MaterialParams:
    """Material and damping parameters (SI).

    ``law``: 'corotational' (linear, Young's modulus ``young``) or 'yeoh' (hyperelastic, coefficients
    ``yeoh`` = (C_10, C_20, C_30), Pa); both with Poisson's ratio ``poisson`` (the small-strain bulk
    modulus). ``ring_stiffness``: the hoop reinforcement of each chamber's lateral wall, tension-only rings
    of line stiffness K (N/m, hoop tension per unit chamber length per unit hoop strain; 0: none), as the
    thread wound on a fibre-reinforced actuator (`softfd_sim.rings`, which says why rings).
    """

    young: float = 5.0e5            # silicone Young's modulus, Pa (law 'corotational')
    poisson: float = 0.40           # see the module docstring: locking of linear tetrahedra
    density: float = 1070.0         # kg/m^3
    cap_young: float = 5.0e7        # Pa
    cap_poisson: float = 0.3
    cap_density: float = 1240.0     # kg/m^3
    rayleigh_mass: float = 0.1      # alpha, 1/s
    rayleigh_stiffness: float = 0.01  # beta, s
    gravity: float = 9.81           # m/s^2, along -z
    law: str = 'corotational'
    yeoh: tuple = ECOFLEX_00_30     # C_10, C_20, C_30, Pa (law 'yeoh')
    ring_stiffness: float = 0.0     # N/m

    def __post_init__(self):
        if not (self.young > 0 and self.cap_young > 0 and self.density > 0 and self.cap_density > 0
                and 0 <= self.poisson < 0.5 and 0 <= self.cap_poisson < 0.5
                and self.rayleigh_mass >= 0 and self.rayleigh_stiffness >= 0 and self.gravity >= 0
                and self.law in ('corotational', 'yeoh') and len(self.yeoh) == 3 and self.yeoh[0] > 0
                and 0 <= self.ring_stiffness < np.inf):
            raise ValueError(f'invalid material parameters: {self}')

    def silicone(self) -> Material:
        """The segments' material."""
        if self.law == 'yeoh':
            c1, c2, c3 = self.yeoh
            return Yeoh(c1=c1, c2=c2, c3=c3, bulk=bulk_modulus(2 * c1, self.poisson))
        return CorotationalLinear(young=self.young, poisson=self.poisson)

    def cap(self) -> Material:
        """The cap's material (a stiff plastic: small strain, corotational linear)."""
        return CorotationalLinear(young=self.cap_young, poisson=self.cap_poisson)


def prototype_plant() -> tuple[MaterialParams, PneumaticParams]:
    """The prototype-scale plant (issue #14; softfd_sim/README.md): Ecoflex 00-30 (Yeoh, nu = 0.45), each
    chamber's wall reinforced by tension-only hoop rings of line stiffness 6 kN/m (a layer of E_f = 1 MPa,
    6 mm thick), pumps that stall at 52.5 kPa (small 12 V diaphragm pumps give 40-65 kPa) and vacuum pumps
    relieved at -5 kPa (under more vacuum a chamber the others bend the trunk over buckles and collapses
    until its walls would touch, which the model has no contact for). Full inflation lifts the tip by
    50-70 mm both on the default mesh and on the paper-size one (softfd_sim/README.md)."""
    return (MaterialParams(law='yeoh', poisson=0.45, ring_stiffness=6.0e3),
            PneumaticParams(stall_pressure=5.25e4, vacuum_pressure=-5.0e3))


def legacy_plant() -> tuple[MaterialParams, PneumaticParams]:
    """The plant of sessions 1-7: corotational linear silicone (E = 500 kPa, nu = 0.40), unreinforced
    chambers, pumps stalling at 100 kPa; the tip moves 7 mm at full inflation (issue #14)."""
    return MaterialParams(), PneumaticParams()


PLANTS = {'prototype': prototype_plant, 'legacy': legacy_plant}


def plant(name: str) -> tuple[MaterialParams, PneumaticParams]:
    """The named plant's (material, pneumatics): 'prototype' or 'legacy'; ValueError for another name."""
    if name not in PLANTS:
        raise ValueError(f'plant must be one of {", ".join(sorted(PLANTS))}, got {name!r}')
    return PLANTS[name]()


class SimulationError(RuntimeError):
    """The simulation left its valid range (a non-finite state)."""


class TrunkSimulator:
    """The three-segment trunk: state, inputs, faults and outputs, advanced in steps of ``dt``.

    Parameters
    ----------
    mesh : a `TetMesh`, or a resolution name for `build_trunk_mesh` (default 'default').
    material, pneumatics : parameter sets.
    dt : time step, s.
    markers : (5, 3) marker positions in the cap frame, m.
    solver_tol : the full solver's CG tolerance (`ImplicitEuler`).
    """

    def __init__(self, mesh: TetMesh | str = 'default', material: MaterialParams = MaterialParams(),
                 pneumatics: PneumaticParams = PneumaticParams(), dt: float = 0.01,
                 markers: np.ndarray = DEFAULT_MARKERS, solver_tol: float = 1e-4):
        self.mesh = build_trunk_mesh(resolution=mesh) if isinstance(mesh, str) else mesh
        self.material, self.pneumatics, self.dt = material, pneumatics, float(dt)
        m = self.mesh
        cap = m.material == MATERIAL_CAP
        density = np.where(cap, material.cap_density, material.density)
        rings = None
        if material.ring_stiffness:
            g = m.geometry
            rings = Rings.from_line_stiffness(m.nodes, *hoop_edges(m, g.segment_centers(), g.chamber_radius),
                                              material.ring_stiffness)
        self.elasticity = Elasticity(m.nodes, m.tets, (material.silicone(), material.cap()), region=cap.astype(int),
                                     rings=rings)
        self.node_mass = lumped_masses(m.nodes, m.tets, density)
        self.gravity_force = np.zeros((m.n_nodes, 3))
        self.gravity_force[:, 2] = -material.gravity * self.node_mass
        self.markers_local = np.asarray(markers, float)
        if self.markers_local.ndim != 2 or self.markers_local.shape[1] != 3:
            raise ValueError('markers must be a (K, 3) array of positions in the cap frame')
        self.chambers = ChamberSurfaces(m.chamber_faces, m.n_nodes)
        self._cap_ref = m.nodes[m.cap_top]
        self._cap_origin = self._cap_ref.mean(axis=0)
        self._segment_of_node = self._assign_segments()
        self.faults = FaultSchedule()
        self._anchor = None
        self._settled = None          # the rest shape under gravity (`reset` finds it, or `_make_solver` gives it)
        self._make_solver(solver_tol)
        self.reset()

    def _make_solver(self, solver_tol: float) -> None:
        """The full FEM's backward Euler (`ImplicitEuler`) as ``solver``."""
        m = self.material
        self.solver = ImplicitEuler(self.node_mass, self.elasticity, self.mesh.fixed, self.dt, m.rayleigh_mass,
                                    m.rayleigh_stiffness, tol=solver_tol)

    # --- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to rest: at the equilibrium under gravity, still, chambers at ambient pressure, no faults, t = 0."""
        self.time = 0.0
        self.steps = 0
        if self._settled is None:      # the rest shape under gravity, once (a few Newton steps)
            self._settled, _ = static_equilibrium(self.node_mass, self.elasticity, self.mesh.fixed,
                                                  lambda _x: self.gravity_force, self.mesh.nodes.copy())
        self.x = self._settled.copy()
        self.v = np.zeros_like(self.x)
        self.u = np.zeros(3)
        self._rest_volume = self.chamber_volume()
        self.air_mass = ambient_mass(self._rest_volume, self.pneumatics)
        self.faults = FaultSchedule()
        self._set_restraints()

    @property
    def rest_shape(self) -> np.ndarray:
        """(N, 3) node positions at rest under gravity (the equilibrium `reset` starts from), m."""
        return self._settled

    @property
    def q_rest(self) -> np.ndarray:
        """Rest node positions, flattened (n = 3N,), m."""
        return self.mesh.nodes.reshape(-1)

    def chamber_volume(self) -> np.ndarray:
        """(3,) current chamber volumes, m^3."""
        return self.chambers.volumes(self.x)

    def gauge_pressure(self) -> np.ndarray:
        """(3,) chamber gauge pressures, Pa."""
        return gauge_pressure(self.air_mass, self.chamber_volume(), self.pneumatics)

    def equilibrium(self, gauge, tol: float = 1e-4, start: np.ndarray | None = None) -> np.ndarray:
        """Node positions (N, 3), m, of the trunk at rest under gravity with its chambers held at the gauge
        pressures ``gauge`` (3,), Pa (a follower load: `static_equilibrium` with mixing, stopped when an
        iteration moves no node by more than ``tol`` of the largest displacement), from the rest shape (or
        from ``start`` (N, 3), m: an equilibrium at nearby pressures, for a continuation) and without
        stuck-segment restraints. The simulation state (x, v, air, time) is left alone; the
        elasticity's element rotations and tangents (`R`, `state`, `J`, `inverted`) are then those of the
        equilibrium until the next step. RuntimeError if it does not converge in 200 iterations."""
        gauge = np.asarray(gauge, float).reshape(-1)
        if gauge.shape != (3,) or not np.all(np.isfinite(gauge)):
            raise ValueError(f'gauge must be 3 finite pressures, got {gauge}')
        if start is not None and (np.shape(start) != self.x.shape or not np.all(np.isfinite(start))):
            raise ValueError(f'start must be finite node positions of shape {self.x.shape}, got shape {np.shape(start)}')
        x, _ = static_equilibrium(self.node_mass, self.elasticity, self.mesh.fixed,
                                  lambda x: self.gravity_force + self.chambers.forces(x, gauge),
                                  self._settled if start is None else np.asarray(start, float), tol=tol,
                                  max_steps=200, mixing=4)
        return x

    # --- outputs -------------------------------------------------------------------------------
    def end_effector(self) -> np.ndarray:
        """y (6,): end-effector position (m) and velocity (m/s) in softfd_base."""
        top = self.mesh.cap_top
        return np.concatenate([self.x[top].mean(axis=0), self.v[top].mean(axis=0)])

    def cap_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, t): the cap frame's orientation and origin (the end-effector point), m."""
        R, t = kabsch(self._cap_ref, self.x[self.mesh.cap_top])
        return R, R @ self._cap_origin + t

    def markers(self, pose: tuple | None = None) -> np.ndarray:
        """(K, 3) marker positions in softfd_base, m (``pose``: a `cap_pose` already computed)."""
        R, origin = self.cap_pose() if pose is None else pose
        return origin + self.markers_local @ R.T

    def energy(self) -> dict:
        """Energies, J: kinetic, elastic, gravitational (datum z = 0) and pneumatic.

        The pneumatic term is the potential of the chamber air on the walls at
        constant mass (valves closed), U = sum_i p_atm V_i - m_i R T ln(V_i / V_i,rest):
        its change is minus the work of the gauge pressure, -integral p_g dV.
        """
        kinetic = 0.5 * float(np.einsum('n,ni,ni->', self.node_mass, self.v, self.v))
        volume = self.chamber_volume()
        pneumatic = float(np.sum(self.pneumatics.p_atm * volume - self.air_mass * R_AIR
                                 * self.pneumatics.temperature * np.log(volume / self._rest_volume)))
        return {'kinetic': kinetic, 'elastic': self.elasticity.energy(self.x),
                'gravity': float(self.material.gravity * self.node_mass @ self.x[:, 2]),
                'pneumatic': pneumatic}

    # --- faults ------------------------------------------------------------------------------
    def inject_fault(self, fault: Fault) -> Fault:
        """Schedule a fault (see `softfd_sim.faults`); it starts at its onset (or now)."""
        fault = self.faults.inject(fault, self.time)
        self._activate_due()
        return fault

    def clear_faults(self, kind=FaultType.NONE, segment: int = 255) -> list[Fault]:
        """Clear faults by type (NONE: every type) and segment (255: every segment)."""
        removed = self.faults.clear(kind, segment)
        if any(f.type == FaultType.SEGMENT_STUCK for f in removed):
            self._set_restraints()
        return removed

    def _activate_due(self) -> list[Fault]:
        started = self.faults.advance(self.time)
        if any(f.type == FaultType.SEGMENT_STUCK for f in started):
            self._set_restraints()
        return started

    def _assign_segments(self) -> np.ndarray:
        """Segment index (0-2) of each node: the nearest segment axis; -1 for cap nodes."""
        geometry = self.mesh.geometry
        seg, _ = nearest_axis(self.mesh.nodes, geometry.segment_centers())
        seg[self.mesh.nodes[:, 2] > geometry.segment_length + 1e-9] = -1
        return seg

    def gripped_nodes(self, segment: int) -> np.ndarray:
        """Nodes a SEGMENT_STUCK restraint holds: the segment's outer surface over its upper two thirds."""
        geometry = self.mesh.geometry
        nodes = self.mesh.nodes
        radial = np.linalg.norm(nodes[:, :2] - geometry.segment_centers()[segment], axis=1)
        on_surface = radial >= geometry.segment_width / 2 * (1 - 1e-9)
        z = nodes[:, 2]
        return np.flatnonzero((self._segment_of_node == segment) & on_surface
                              & (z >= geometry.segment_length / 3) & (z <= geometry.segment_length + 1e-9))

    def _set_restraints(self) -> None:
        k = np.zeros(3 * self.mesh.n_nodes)
        anchor = np.full_like(self.x, np.nan)
        for segment, fault in self.faults.stuck().items():
            nodes = self.gripped_nodes(segment)
            k.reshape(-1, 3)[nodes] = fault.magnitude * STUCK_STIFFNESS / len(nodes)
            previous = self._anchor[nodes] if self._anchor is not None else np.full((len(nodes), 3), np.nan)
            anchor[nodes] = np.where(np.isnan(previous), self.x[nodes], previous)
        self._anchor = anchor
        self._k_restraint = k.reshape(-1, 3)
        self._apply_restraint()

    def _apply_restraint(self) -> None:
        """Give the solver the restraint stiffness (`_k_restraint`, its anchors `_anchor`)."""
        self.solver.set_restraint(self._k_restraint.reshape(-1))

    # --- stepping ------------------------------------------------------------------------------
    def _external(self, gauge: np.ndarray, area: np.ndarray):
        """Non-elastic forces at the step's start configuration (the solver evaluates it there): gravity, the
        chambers' gauge pressures (3,), Pa, on the walls of face area vectors ``area`` and the restraints."""
        pressure = self.chambers.forces_from_areas(area, gauge)

        def forces(x):
            f = self.gravity_force + pressure
            held = ~np.isnan(self._anchor[:, 0])
            if held.any():
                f[held] -= self._k_restraint[held] * (x[held] - self._anchor[held])
            return f
        return forces

    def _command(self, u) -> None:
        """Take the step's command u (3,) in [-1, 1] (clipped; ValueError if not 3 finite numbers) and start
        the faults that are due."""
        u = np.asarray(u, float).reshape(-1)
        if u.shape != (3,) or not np.isfinite(u).all():
            raise ValueError(f'command must be 3 finite numbers, got {u}')
        self.u = np.minimum(np.maximum(u, -1.0), 1.0)
        self._activate_due()

    def _advance_air(self, gauge: np.ndarray) -> None:
        """The air the pumps move over the step (forward Euler, `pneumatics.mass_flow` at ``gauge``), then the
        clock."""
        flow = mass_flow(self.u, gauge, self.pneumatics, self.faults.supply_factor(), self.faults.blocked())
        self.air_mass = np.maximum(self.air_mass + self.dt * flow, 1e-9)
        self.time = (self.steps + 1) * self.dt
        self.steps += 1

    def step(self, u) -> None:
        """Advance one step of dt with the command u (3,) in [-1, 1] (clipped; non-finite rejected)."""
        self._command(u)
        volume, area = self.chambers.volumes_and_areas(self.x)
        gauge = gauge_pressure(self.air_mass, volume, self.pneumatics)
        x, v = self.solver.step(self.x, self.v, self._external(gauge, area))
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            raise SimulationError(f'non-finite state at t = {self.time:.3f} s')
        self.x, self.v = x, v
        self._advance_air(gauge)
