"""What ``fem_sim`` does each step, without ROS: commands in, outputs out.

`SimDriver` owns a `TrunkSimulator` and adds what a running simulator needs
around it: command validation and a command watchdog (no valid command for
``command_timeout`` s: u = 0, pumps off and valves closed, as the hardware
watchdog does), stamped commands that act ``command_latency`` after their
stamp (fem_sim's lockstep: `command` with a stamp, `ready`), the mocap
stand-in (`softfd_sim.mocap_model`), the optional
reduced-state projection (`softfd_sim.basis_file`), fault injection with
change reports, and timing statistics. The node converts its plain results
to messages.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from softfd_sim import PROTOTYPE_REDUCED_MODEL, basis_file, npz_io, reduced_model
from softfd_sim.faults import Fault, FaultType
from softfd_sim.mesh import RESOLUTIONS, build_trunk_mesh
from softfd_sim.mocap_model import MocapModel
from softfd_sim.reduced_trunk import ReducedTrunk
from softfd_sim.rigid import matrix_to_quaternion
from softfd_sim.trunk import TrunkSimulator, plant

MARKER_LABELS = tuple(f'cap_{i}' for i in range(5))
PACKAGED = 'packaged'         # reduced_model: the converged trunk shipped with softfd_sim (PROTOTYPE_REDUCED_MODEL)


def reduced_model_file(value: str) -> str:
    """The reduced-model file a ``reduced_model`` parameter names: '' none (the full FEM), 'packaged' the one
    shipped with softfd_sim, else the path itself."""
    return str(PROTOTYPE_REDUCED_MODEL) if value == PACKAGED else value


@dataclass(frozen=True)
class DriverConfig:
    """fem_sim's parameters (SI units); `validate` names any that is wrong."""

    mesh: str = 'default'
    element_order: int = 1            # 1: linear tetrahedra, 2: quadratic (softfd_sim.elements)
    reduced_model: str = ''           # a reduced_model file: step the hyper-reduced plant (softfd_sim.reduced_model);
                                      # 'packaged': the converged trunk shipped with softfd_sim
    plant: str = 'prototype'          # softfd_sim.trunk.PLANTS: 'prototype' or 'legacy'
    dt: float = 0.01
    command_timeout: float = 0.25
    mocap_noise_std: float = 1.0e-4   # m per marker coordinate, a lab's optical system (0.02-0.15 mm)
    mocap_dropout_rate: float = 0.01  # markers hidden per frame
    mocap_latency: float = 0.01       # s from capture to delivery
    seed: int = 0
    basis_file: str = ''
    command_latency: float = 0.01     # s from a stamped command's stamp to the first step it acts in

    def validate(self) -> None:
        if self.mesh not in RESOLUTIONS:
            raise ValueError(f'parameter mesh: {self.mesh!r} is not one of {", ".join(sorted(RESOLUTIONS))}')
        if self.element_order not in (1, 2) or isinstance(self.element_order, bool):
            raise ValueError(f'parameter element_order: 1 (linear) or 2 (quadratic tetrahedra), got {self.element_order!r}')
        try:
            plant(self.plant)
        except ValueError as exc:
            raise ValueError(f'parameter {exc}') from None
        if not (np.isfinite(self.dt) and 1e-4 <= self.dt <= 0.05):
            raise ValueError(f'parameter dt: {self.dt} s is outside [0.0001, 0.05]')
        if not (np.isfinite(self.command_timeout) and self.command_timeout > 0):
            raise ValueError(f'parameter command_timeout: must be > 0 s, got {self.command_timeout}')
        if not (np.isfinite(self.command_latency) and 0 <= self.command_latency < self.command_timeout):
            raise ValueError(f'parameter command_latency: must be in [0, command_timeout) s, got {self.command_latency}')


@dataclass
class StepResult:
    time: float                       # sim time after the step, s
    u_applied: np.ndarray             # (3,)
    watchdog_tripped: bool
    y: np.ndarray                     # (6,) end-effector position, velocity (truth)
    orientation: np.ndarray           # (4,) cap orientation quaternion x, y, z, w
    pressure: np.ndarray              # (3,) gauge Pa
    frames: list                      # MocapFrame delivered this step
    x_r: np.ndarray | None            # reduced state, if a basis is loaded
    faults_changed: bool              # a scheduled fault became active in this step (or first step)
    step_seconds: float = 0.0         # wall time of the step


@dataclass
class Counters:
    commands: int = 0
    rejected_commands: int = 0
    watchdog_trips: int = 0


#: what ``ros2 run softfd_sim fem_sim`` simulates without parameters: the demo's plant (the converged trunk, its
#: hyper-reduced model shipped with softfd_sim), so that a newcomer's first run by hand is the plant the demo's
#: model was trained on. DriverConfig's own defaults stay the plain linear FEM, the library's.
SHIPPED = DriverConfig(element_order=2, reduced_model='packaged')


def plant_identity(config: DriverConfig) -> str:
    """The simulated plant in one line, as a model file records the plant it was trained on and fd_monitor's
    ``plant`` parameter names the plant it monitors: the plant, its mesh, its elements and what steps it (the
    full FEM, or a reduced model by its content hash). ValueError if the reduced model file has no hash."""
    elements = 'quadratic' if config.element_order == 2 else 'linear'
    stepped = 'full FEM'
    if config.reduced_model:
        try:
            stepped = f'reduced model {npz_io.stored_hash(reduced_model_file(config.reduced_model))[:12]}'
        except (OSError, ValueError) as exc:
            raise ValueError(f'parameter reduced_model: {exc}') from None
    return f'{config.plant} trunk, mesh {config.mesh}, {elements} tetrahedra, {stepped}'


def simulator(config: DriverConfig) -> TrunkSimulator:
    """The trunk the configuration names: its mesh, element order and plant, stepped by the full FEM or, with
    ``reduced_model``, by that hyper-reduced model. ValueError names the parameter that is wrong."""
    config.validate()
    mesh = build_trunk_mesh(resolution=config.mesh, order=config.element_order)
    if not config.reduced_model:
        return TrunkSimulator(mesh, *plant(config.plant), dt=config.dt)
    try:
        return ReducedTrunk(mesh, *plant(config.plant), dt=config.dt,
                            model=reduced_model.load(reduced_model_file(config.reduced_model)))
    except (OSError, ValueError) as exc:
        raise ValueError(f'parameter reduced_model: {exc}') from None


class SimDriver:
    def __init__(self, config: DriverConfig):
        self.sim = simulator(config)
        self.config = config
        self.mocap = MocapModel(config.mocap_noise_std, config.mocap_dropout_rate, config.mocap_latency,
                                config.seed)
        self.projector = None
        if config.basis_file:
            arrays, _, basis_id = basis_file.load(config.basis_file)
            self.projector = basis_file.ReducedProjector(arrays, basis_id)
            self.projector.check_state_size(3 * self.sim.mesh.n_nodes)
        self.counters = Counters()
        self._u = np.zeros(3)
        self._last_command_time = None     # sim time of the last valid command
        self._stamped = deque()            # (stamp, u) of stamped commands not yet in force, in stamp order
        self._newest_stamp = -np.inf
        self._watchdog = True              # no command yet: hold
        self._faults_changed = True        # publish the (empty) truth at start

    # --- inputs --------------------------------------------------------------------------------
    def command(self, u, stamp: float | None = None) -> str | None:
        """Take a command (3 values in [-1, 1]); returns None, or why it was rejected (nothing applied).

        Unstamped, it acts from the next step on (the newest received wins). With its ``stamp`` (sim s),
        it acts from the first step that starts at or after stamp + ``command_latency``, whenever it
        arrived: the plant's input is then fixed by the stamps alone (lockstep, with `ready`)."""
        u = np.asarray(u, float).reshape(-1)
        problem = None
        if u.shape != (3,):
            problem = f'actuator command needs 3 values, got {u.size}'
        elif not np.all(np.isfinite(u)):
            problem = f'actuator command has a non-finite value {u.tolist()}'
        elif stamp is not None and not stamp >= self._newest_stamp:
            problem = f'actuator command stamped {stamp:.3f} s after one stamped {self._newest_stamp:.3f} s'
        if problem:
            self.counters.rejected_commands += 1
            return problem
        if stamp is None:
            self._u = np.clip(u, -1.0, 1.0)
        else:
            self._stamped.append((float(stamp), np.clip(u, -1.0, 1.0)))
            self._newest_stamp = float(stamp)
        self._last_command_time = self.sim.time
        self.counters.commands += 1
        return None

    def ready(self) -> bool:
        """Whether the next step's stamped command is known: one stamped at or after (time - latency) has
        arrived (stamps only grow), or no command can be due yet (time < latency)."""
        due = self.sim.time - self.config.command_latency
        return due < -1e-9 or self._newest_stamp >= due - 1e-9

    def inject(self, fault: Fault) -> tuple[bool, str]:
        """Schedule a fault (active at once if its onset is now or past); (accepted, message)."""
        try:
            fault = self.sim.inject_fault(fault)
        except ValueError as exc:
            return False, str(exc)
        return True, (f'{fault.type.name.lower()} on segment {fault.segment} (magnitude {fault.magnitude:g}) '
                      f'from t = {fault.onset:.3f} s')

    def clear(self, kind, segment: int) -> tuple[bool, str, int]:
        """Clear faults by type and segment; (valid request, message, number removed)."""
        try:
            removed = self.sim.clear_faults(FaultType.parse(kind), segment)
        except ValueError as exc:
            return False, str(exc), 0
        return True, f'cleared {len(removed)} fault(s)', len(removed)

    # --- stepping ------------------------------------------------------------------------------
    def step(self) -> StepResult:
        sim = self.sim
        due = sim.time - self.config.command_latency + 1e-9
        while self._stamped and self._stamped[0][0] <= due:
            self._u = self._stamped.popleft()[1]
        stale = self._last_command_time is None or sim.time - self._last_command_time > self.config.command_timeout
        if stale and not self._watchdog:
            self.counters.watchdog_trips += 1
        self._watchdog = stale
        u = np.zeros(3) if stale else self._u
        active_before = len(sim.faults.active)
        start = time.perf_counter()
        sim.step(u)
        seconds = time.perf_counter() - start
        changed = self._faults_changed or len(sim.faults.active) != active_before
        self._faults_changed = False
        pose = sim.cap_pose()
        self.mocap.capture(sim.time, sim.markers(pose))
        return StepResult(
            time=sim.time, u_applied=sim.u.copy(), watchdog_tripped=stale, y=sim.end_effector(),
            orientation=matrix_to_quaternion(pose[0]), pressure=sim.gauge_pressure(),
            frames=self.mocap.deliver(sim.time),
            x_r=self.projector(sim.x.reshape(-1), sim.v.reshape(-1)) if self.projector else None,
            faults_changed=changed, step_seconds=seconds)

    @property
    def plant_model(self) -> str:
        """What steps the trunk, for diagnostics: the full FEM (its element order and cells) or the reduced model."""
        sim = self.sim
        cells = len(sim.elasticity.cells)
        if isinstance(sim, ReducedTrunk):
            m = sim.model
            return f'reduced: r = {m.r}, {len(m.cells)} of {cells} cells, from {self.config.reduced_model}'
        return f'full FEM: {"quadratic" if self.config.element_order == 2 else "linear"} tetrahedra, {cells} cells'

    @property
    def active_faults(self) -> list[Fault]:
        return list(self.sim.faults.active)

