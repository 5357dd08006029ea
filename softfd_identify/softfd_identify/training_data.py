"""Training and evaluation data: (t, u, y[, x_r]) series from rosbag2 bags or snapshot files.

The identifier needs u and y (output feedback, eqs. 17-18) or u and x_r
(state feedback, eq. 15) on a uniform time grid. `from_bag` reads
``actuator_cmd`` (u), ``end_effector`` (y) and, when present,
``reduced_state`` (x_r) by their header stamps, keeps only valid samples, and
`Series.resample` puts them on a grid of step dt: y and x_r linearly
interpolated, u held from its last message (zero-order hold, as the pumps
do), and the data split where samples are missing for more than
``max_gap`` s, so a mocap dropout never becomes an interpolated straight line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softfd_sim import snapshots
from softfd_sim.ros_time import to_seconds, to_stamp

TOPICS = {'u': 'actuator_cmd', 'y': 'end_effector', 'x_r': 'reduced_state'}


@dataclass
class Series:
    """One contiguous record: t (s,) s, u (s, m), y (s, p) m and m/s, x_r (s, r) or None."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    x_r: np.ndarray | None = None
    source: str = ''

    def __post_init__(self):
        n = len(self.t)
        if n < 2 or self.u.shape[0] != n or self.y.shape[0] != n or (self.x_r is not None and len(self.x_r) != n):
            raise ValueError(f'{self.source}: a series needs >= 2 samples and equal lengths '
                             f'(t {len(self.t)}, u {self.u.shape}, y {self.y.shape})')
        if np.any(np.diff(self.t) <= 0):
            raise ValueError(f'{self.source}: time stamps must increase')

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def after(self, skip: float, t0: float | None = None) -> 'Series | None':
        """The part from (t0, default t[0]) + skip on, or None if fewer than 2 samples are left."""
        keep = self.t >= (self.t[0] if t0 is None else t0) + skip - 1e-9
        if np.count_nonzero(keep) < 2:
            return None
        return Series(self.t[keep], self.u[keep], self.y[keep],
                      None if self.x_r is None else self.x_r[keep], self.source)


def skip_start(series: list[Series], skip: float) -> list[Series]:
    """Drop the first ``skip`` s of each recording (a start-up transient), counted from the recording's
    first sample: the parts a gap split a recording into lose nothing more."""
    first = {}
    for s in series:
        first[s.source] = min(first.get(s.source, np.inf), s.t[0])
    kept = [s.after(skip, first[s.source]) for s in series]
    return [s for s in kept if s is not None]


@dataclass
class Samples:
    """Irregular, time-ordered samples of one signal: t (k,), values (k, d)."""

    t: np.ndarray
    values: np.ndarray
    rejected: int = 0

    @classmethod
    def of(cls, pairs: list, width: int, name: str) -> 'Samples':
        t = np.array([p[0] for p in pairs], float)
        values = np.array([p[1] for p in pairs], float).reshape(len(pairs), width)
        order = np.argsort(t, kind='stable')
        t, values = t[order], values[order]
        ok = np.all(np.isfinite(values), axis=1) & np.isfinite(t)
        ok[1:] &= np.diff(t) > 0                        # duplicates: keep the first
        return cls(t[ok], values[ok], int(np.count_nonzero(~ok)))


def _covered(s: Samples, grid: np.ndarray, max_gap: float) -> np.ndarray:
    """Grid points that lie between two samples of ``s`` at most ``max_gap`` apart (or on a sample)."""
    right = np.clip(np.searchsorted(s.t, grid), 1, len(s.t) - 1)
    on_sample = np.isclose(s.t[right], grid, rtol=0, atol=1e-9) | np.isclose(s.t[right - 1], grid, rtol=0, atol=1e-9)
    return on_sample | ((s.t[right] - s.t[right - 1] <= max_gap) & (s.t[right - 1] <= grid) & (grid <= s.t[right]))


def resample(u: Samples, y: Samples, x_r: Samples | None, dt: float, max_gap: float,
             source: str = '') -> list[Series]:
    """Uniform-grid series over the common span, split where y (or x_r) has a gap longer than ``max_gap``."""
    if len(u.t) == 0 or len(y.t) < 2 or (x_r is not None and len(x_r.t) < 2):
        raise ValueError(f'{source}: too few valid samples (u {len(u.t)}, y {len(y.t)}'
                         + (f', x_r {len(x_r.t)})' if x_r is not None else ')'))
    signals = [y] if x_r is None else [y, x_r]
    start, stop = max(s.t[0] for s in signals + [u]), min(s.t[-1] for s in signals)
    grid = start + dt * np.arange(max(int(np.floor((stop - start) / dt + 1e-9)) + 1, 0))
    ok = np.logical_and.reduce([_covered(s, grid, max_gap) for s in signals]) if len(grid) else grid > 0
    held = u.values[np.maximum(np.searchsorted(u.t, grid + 1e-9, side='right') - 1, 0)]

    def interp(s: Samples, sel: np.ndarray) -> np.ndarray:
        return np.column_stack([np.interp(grid[sel], s.t, s.values[:, k]) for k in range(s.values.shape[1])])

    series = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        if b - a >= 2:
            sel = slice(a, b)
            series.append(Series(grid[sel], held[sel], interp(y, sel),
                                 interp(x_r, sel) if x_r is not None else None, source))
    if not series:
        raise ValueError(f'{source}: no stretch of valid data longer than one step of {dt} s')
    return series


def read_bag(path, store=None, basis_id: str | None = None) -> dict[str, Samples]:
    """The softfd training topics of a bag as Samples: 'u', 'y', and 'x_r' if recorded.

    Only valid end_effector samples (valid and velocity_valid) are kept; x_r
    only if its messages name ``basis_id`` (when given: else ValueError). Raises
    ValueError (naming the bag and what is wrong) for a missing, unreadable or
    incomplete bag.
    """
    from rosbags.rosbag2 import Reader

    from softfd_identify.bag_types import make_typestore
    store = store or make_typestore()
    pairs = {'u': [], 'y': [], 'x_r': []}
    invalid_y = 0
    try:
        with Reader(path) as reader:
            by_topic = {c.topic.lstrip('/'): c for c in reader.connections}
            missing = [TOPICS[k] for k in ('u', 'y') if TOPICS[k] not in by_topic]
            if missing:
                raise ValueError(f'bag {path} has no {", ".join(missing)} topic (it has: '
                                 f'{", ".join(sorted(by_topic)) or "none"})')
            wanted = [by_topic[TOPICS[k]] for k in TOPICS if TOPICS[k] in by_topic]
            for connection, _, raw in reader.messages(connections=wanted):
                msg = store.deserialize_cdr(raw, connection.msgtype)
                topic = connection.topic.lstrip('/')
                if topic == TOPICS['u']:
                    pairs['u'].append((to_seconds(msg.header.stamp), msg.u))
                elif topic == TOPICS['y']:
                    if msg.valid and msg.velocity_valid:
                        p, v = msg.position, msg.velocity
                        pairs['y'].append((to_seconds(msg.header.stamp), (p.x, p.y, p.z, v.x, v.y, v.z)))
                    else:
                        invalid_y += 1
                else:
                    if basis_id is not None and msg.basis_id != basis_id:
                        raise ValueError(f'bag {path}: reduced_state is in basis {msg.basis_id[:12]!r}, '
                                         f'not the given basis {basis_id[:12]!r}')
                    pairs['x_r'].append((to_seconds(msg.header.stamp), msg.x_r))
    except ValueError:
        raise
    except Exception as exc:     # rosbags raises several error types for damaged bags
        raise ValueError(f'cannot read bag {path}: {exc}') from None
    out = {'u': Samples.of(pairs['u'], 3, 'u'), 'y': Samples.of(pairs['y'], 6, 'y')}
    out['y'].rejected += invalid_y
    if pairs['x_r']:
        out['x_r'] = Samples.of(pairs['x_r'], len(pairs['x_r'][0][1]), 'x_r')
    return out


def write_bag(path, t_u, u, t_y, y, valid=None, store=None) -> None:
    """Write commands u (k, 3) at stamps t_u and outputs y (j, 6) at t_y as an ``actuator_cmd`` +
    ``end_effector`` bag (mcap, format 9; receive time = stamp), e.g. to turn a simulated or logged run
    into what `record` would have written. ``valid`` (j,) marks samples valid (default all)."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from softfd_identify.bag_types import make_typestore
    store = store or make_typestore()
    T = store.types

    def header(t):
        stamp = to_stamp(t)                    # the nodes' rounding, as rosbags' own Time type
        return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=stamp.sec, nanosec=stamp.nanosec),
                                        frame_id='softfd_base')

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        if len(t_u):
            c = writer.add_connection('/' + TOPICS['u'], 'softfd_msgs/msg/ActuatorCommand', typestore=store)
            for tk, uk in zip(t_u, u):
                msg = T[c.msgtype](header=header(tk), u=np.asarray(uk, float))
                writer.write(c, int(round(tk * 1e9)), store.serialize_cdr(msg, c.msgtype))
        if len(t_y):
            c = writer.add_connection('/' + TOPICS['y'], 'softfd_msgs/msg/EndEffectorState', typestore=store)
            for k, (tk, yk) in enumerate(zip(t_y, y)):
                ok = True if valid is None else bool(valid[k])
                msg = T[c.msgtype](
                    header=header(tk), position=T['geometry_msgs/msg/Point'](x=yk[0], y=yk[1], z=yk[2]),
                    velocity=T['geometry_msgs/msg/Vector3'](x=yk[3], y=yk[4], z=yk[5]),
                    orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0), valid=ok,
                    velocity_valid=ok, status=0 if ok else 2, markers_used=5, fit_residual=0.0)
                writer.write(c, int(round(tk * 1e9)), store.serialize_cdr(msg, c.msgtype))


def from_bag(path, dt: float = 0.01, max_gap: float = 0.1, use_state: bool = True, basis_id: str | None = None,
             store=None) -> list[Series]:
    """Series of a bag (see the module docstring); x_r only if ``use_state`` and recorded (in ``basis_id``)."""
    samples = read_bag(path, store, basis_id if use_state else None)
    return resample(samples['u'], samples['y'], samples.get('x_r') if use_state else None, dt, max_gap,
                    str(path))


def from_snapshots(path, basis=None) -> Series:
    """The series of a snapshot file (already on a uniform grid); x_r projected with ``basis`` if given."""
    arrays, _ = snapshots.load(path)
    x_r = basis.project(arrays['q'], arrays['v']) if basis is not None else None
    return Series(arrays['t'], arrays['u'], arrays['y'], x_r, str(path))


def load(paths, dt: float = 0.01, use_state: bool = True, basis=None) -> list[Series]:
    """Series from bag folders and snapshot files (``.npz``), in order."""
    out = []
    for path in paths:
        if Path(path).suffix == '.npz':
            out.append(from_snapshots(path, basis if use_state else None))
        else:
            out.extend(from_bag(path, dt, use_state=use_state and basis is not None,
                                basis_id=basis.basis_id if basis is not None else None))
    return out
