"""Snapshot runs: the state trajectories the POD needs (paper eq. 4, Section IV-D1).

`record` runs an input program on a `TrunkSimulator` headless and keeps every
``every``-th step: t (s,), u (s, 3), y (s, 6), q and v (s, n = 3N, node
positions m and velocities m/s, flattened xyz) and q_rest (n,). The paper
stores 1200 snapshots. ``ee_nodes`` are the nodes whose mean is the end
effector (the output selection C of eq. 10). The file (kind ``snapshots``, see `softfd_sim.npz_io`
and docs/file_formats.md) is what ``sim_snapshots`` writes and the POD reads.
"""

from __future__ import annotations

import numpy as np

from softfd_sim import npz_io
from softfd_sim.input_program import InputProgram
from softfd_sim.trunk import TrunkSimulator

KIND, VERSION = 'snapshots', 1
ARRAYS = ('t', 'u', 'y', 'q', 'v', 'q_rest', 'ee_nodes')


def record(sim: TrunkSimulator, program: InputProgram, duration: float, every: int = 1,
           progress=None) -> dict:
    """Run ``program`` for ``duration`` s from the simulator's current state; return the snapshot arrays.

    ``progress``: a bar (`tqdm`) told ``update(1)`` per step, or None."""
    if not duration > 0 or every < 1:
        raise ValueError('duration must be > 0 and every >= 1')
    n_steps = int(round(duration / sim.dt))
    count = n_steps // every
    n = 3 * sim.mesh.n_nodes
    out = {'t': np.empty(count), 'u': np.empty((count, 3)), 'y': np.empty((count, 6)),
           'q': np.empty((count, n)), 'v': np.empty((count, n)), 'q_rest': sim.q_rest.copy(),
           'ee_nodes': sim.mesh.cap_top.copy()}
    k = 0
    for step in range(1, n_steps + 1):
        u = program(sim.time)
        sim.step(u)
        if step % every == 0 and k < count:
            out['t'][k], out['u'][k], out['y'][k] = sim.time, sim.u, sim.end_effector()
            out['q'][k], out['v'][k] = sim.x.reshape(-1), sim.v.reshape(-1)
            k += 1
        if progress is not None:
            progress.update(1)
    return out


def sim_metadata(sim: TrunkSimulator) -> dict:
    """What a snapshot file records of the simulator that made it: step, mesh, material and pneumatics."""
    return {'dt': sim.dt, 'mesh': sim.mesh.info, 'material': sim.material.__dict__,
            'pneumatics': sim.pneumatics.__dict__}


def save(path, arrays: dict, metadata: dict) -> str:
    """Write a snapshot file; returns its content hash."""
    return npz_io.save(path, KIND, VERSION, {name: arrays[name] for name in ARRAYS}, metadata)


def load(path) -> tuple[dict, dict]:
    """Read a snapshot file: (arrays, metadata); FileFormatError if it is not a valid one."""
    arrays, metadata, digest = npz_io.load(path, KIND, (VERSION,), required=ARRAYS)
    s, n = arrays['q'].shape
    shapes = {'t': (s,), 'u': (s, 3), 'y': (s, 6), 'v': (s, n), 'q_rest': (n,)}
    wrong = [k for k, shape in shapes.items() if arrays[k].shape != shape]
    if wrong:
        raise npz_io.FileFormatError(f'{path}: inconsistent snapshot shapes for {", ".join(wrong)}')
    metadata['content_hash'] = digest
    return arrays, metadata
