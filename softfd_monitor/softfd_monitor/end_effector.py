"""The measured output y (paper eq. 10, p = 6): end-effector position and velocity from motion capture.

`EndEffectorEstimator` turns mocap frames into end-effector states in the
robot base frame ``softfd_base``:

1. input checks: a frame whose stamp is not finite, repeats the previous
   accepted stamp (duplicate) or is older (out of order) is rejected and
   counted; NaN marker positions count as occluded; unknown labels are
   ignored, missing template labels count as occluded; gaps in the accepted
   frames' stamps and the frames they lost are counted (`stream_gaps`);
2. calibration: p_base = R_bm p_mocap + t_bm (``base_from_mocap``);
3. pose: least-squares rigid fit of the marker template (`rigid_fit`), which
   comes from the configuration or is captured from the first
   ``capture_frames`` complete frames with the robot at rest (its frame then
   has the base frame's axes and the markers' centroid as origin); or, for a
   rigid-body driver, the pose itself (`update_pose`);
4. the end-effector point is ``ee_offset`` in the template frame: p_ee = R ee_offset + t;
5. velocity: `velocity_estimator.WindowVelocity` on the stamps.

Status (softfd_msgs/EndEffectorState): OK with every template marker used,
DEGRADED with occluded or rejected ones, INVALID without a trustworthy pose
(nothing then enters the velocity history), STALE is for the node to report
when no valid frame came within its timeout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softfd_monitor.rigid_fit import fit_template
from softfd_monitor.stream_gaps import StreamGaps
from softfd_monitor.velocity_estimator import WindowVelocity
from softfd_sim.rigid import matrix_to_quaternion, quaternion_to_matrix

STATUS_OK, STATUS_DEGRADED, STATUS_INVALID, STATUS_STALE = 0, 1, 2, 3


@dataclass(frozen=True)
class EstimatorConfig:
    """Parameters (SI). ``template`` (K, 3) m in the cap frame, or None to capture it at start-up."""

    labels: tuple = ('cap_0', 'cap_1', 'cap_2', 'cap_3', 'cap_4')
    template: np.ndarray | None = None
    ee_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    base_from_mocap_rotation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    base_from_mocap_translation: np.ndarray = field(default_factory=lambda: np.zeros(3))
    max_fit_residual: float = 0.002
    min_markers: int = 3
    velocity_window: float = 0.05
    max_gap: float = 0.1
    capture_frames: int = 50

    def validate(self) -> None:
        k = len(self.labels)
        if k < 3 or len(set(self.labels)) != k:
            raise ValueError(f'labels: need at least 3 distinct marker labels, got {list(self.labels)}')
        if self.template is not None:
            t = np.asarray(self.template, float)
            if t.shape != (k, 3) or not np.all(np.isfinite(t)):
                raise ValueError(f'template: need {k} x 3 finite positions (one per label), got shape {t.shape}')
            if np.linalg.matrix_rank(t - t.mean(axis=0), tol=1e-6) < 2:
                raise ValueError('template: the markers are collinear, no orientation can be fitted')
        for name, value, size in (('ee_offset', self.ee_offset, 3),
                                  ('base_from_mocap_translation', self.base_from_mocap_translation, 3)):
            if np.asarray(value, float).shape != (size,) or not np.all(np.isfinite(value)):
                raise ValueError(f'{name}: need {size} finite numbers, got {value}')
        quaternion_to_matrix(self.base_from_mocap_rotation)
        if not (self.max_fit_residual > 0 and 3 <= self.min_markers <= k):
            raise ValueError('max_fit_residual must be > 0 m and 3 <= min_markers <= number of labels')
        if not self.capture_frames >= 1:
            raise ValueError('capture_frames must be >= 1')


@dataclass
class Estimate:
    stamp: float
    valid: bool
    status: int
    position: np.ndarray        # (3,) m, softfd_base
    velocity: np.ndarray        # (3,) m/s
    velocity_valid: bool
    orientation: np.ndarray     # (4,) x, y, z, w
    markers_used: int
    fit_residual: float         # m, NaN without a fit
    velocity_delay: float       # s
    reason: str = ''


@dataclass
class Counters:
    accepted: int = 0
    invalid: int = 0
    duplicate: int = 0
    out_of_order: int = 0
    malformed: int = 0


class EndEffectorEstimator:
    def __init__(self, config: EstimatorConfig):
        config.validate()
        self.config = config
        self.labels = list(config.labels)
        self.template = None if config.template is None else np.asarray(config.template, float)
        self._R_bm = quaternion_to_matrix(config.base_from_mocap_rotation)
        self._t_bm = np.asarray(config.base_from_mocap_translation, float)
        self._ee = np.asarray(config.ee_offset, float)
        self._velocity = WindowVelocity(config.velocity_window, max_gap=config.max_gap)
        self._captured: list[np.ndarray] = []
        self.last_stamp = None           # of the last accepted frame
        self.last_valid_stamp = None     # of the last frame with a valid pose
        self.counters = Counters()
        self.gaps = StreamGaps()

    @property
    def capturing(self) -> bool:
        return self.template is None

    def _check_stamp(self, stamp: float) -> str | None:
        if not np.isfinite(stamp):
            self.counters.malformed += 1
            return 'non-finite stamp'
        if self.last_stamp is not None and stamp <= self.last_stamp:
            if stamp == self.last_stamp:
                self.counters.duplicate += 1
                return 'duplicate stamp'
            self.counters.out_of_order += 1
            return f'out-of-order stamp ({stamp:.6f} s after {self.last_stamp:.6f} s)'
        return None

    def update_markers(self, stamp: float, labels, positions, visible=None) -> Estimate | str:
        """One labelled marker frame (positions (M, 3) in the mocap frame, m); an Estimate, or why it was rejected."""
        problem = self._check_stamp(stamp)
        if problem:
            return problem
        positions = np.asarray(positions, float).reshape(-1, 3)
        if len(labels) != len(positions) or (visible is not None and len(visible) != len(labels)):
            self.counters.malformed += 1
            return 'labels, positions and visibility differ in length'
        index = {label: i for i, label in enumerate(labels)}
        observed = np.full((len(self.labels), 3), np.nan)
        seen = np.zeros(len(self.labels), bool)
        for k, label in enumerate(self.labels):
            i = index.get(label)
            if i is not None and (visible is None or visible[i]):
                observed[k] = positions[i]
                seen[k] = np.all(np.isfinite(positions[i]))
        observed = observed @ self._R_bm.T + self._t_bm
        self._accept(stamp)
        if self.capturing:
            return self._capture(stamp, observed, seen)
        fit = fit_template(self.template, observed, seen, self.config.max_fit_residual, self.config.min_markers)
        if not fit.valid:
            return self._invalid(stamp, fit.reason, int(fit.used.sum()), fit.rms)
        status = STATUS_OK if fit.used.all() else STATUS_DEGRADED
        return self._estimate(stamp, fit.R, fit.t, status, int(fit.used.sum()), fit.rms)

    def outputs(self, frames, labels) -> list[tuple[float, np.ndarray]]:
        """y (eq. 10) from marker frames, as fd_monitor takes it from mocap_state.

        frames: objects with ``stamp`` (s), ``positions`` (M, 3) m and ``visible`` (M,), labelled by
        ``labels`` (M,). Returns (stamp s, y (6,): position m, velocity m/s) for every frame with a
        valid pose and velocity, in order; the others are counted as `update_markers` counts them.
        """
        out = []
        for frame in frames:
            e = self.update_markers(frame.stamp, labels, frame.positions, frame.visible)
            if not isinstance(e, str) and e.valid and e.velocity_valid:
                out.append((e.stamp, np.r_[e.position, e.velocity]))
        return out

    def update_pose(self, stamp: float, position, quaternion) -> Estimate | str:
        """A rigid-body pose of the cap frame in the mocap frame (as vrpn/natnet drivers publish)."""
        problem = self._check_stamp(stamp)
        if problem:
            return problem
        try:
            R = quaternion_to_matrix(quaternion)
        except ValueError as exc:
            self.counters.malformed += 1
            return str(exc)
        p = np.asarray(position, float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            self.counters.malformed += 1
            return f'non-finite pose position {p.tolist()}'
        self._accept(stamp)
        return self._estimate(stamp, self._R_bm @ R, self._R_bm @ p + self._t_bm, STATUS_OK, 0, float('nan'))

    def _accept(self, stamp: float) -> None:
        self.last_stamp = stamp
        self.counters.accepted += 1
        self.gaps.add(stamp)

    def _estimate(self, stamp, R, t, status, used, rms) -> Estimate:
        position = R @ self._ee + t
        velocity, velocity_valid, delay = self._velocity.add(stamp, position)
        self.last_valid_stamp = stamp
        return Estimate(stamp, True, status, position, velocity, velocity_valid, matrix_to_quaternion(R),
                        used, rms, delay)

    def _invalid(self, stamp, reason, used=0, rms=float('nan')) -> Estimate:
        self.counters.invalid += 1
        return Estimate(stamp, False, STATUS_INVALID, np.full(3, np.nan), np.full(3, np.nan), False,
                        np.array([0.0, 0.0, 0.0, 1.0]), used, rms, float('nan'), reason)

    def _capture(self, stamp, observed, seen) -> Estimate:
        if seen.all():
            self._captured.append(observed)
        if len(self._captured) >= self.config.capture_frames:
            mean = np.mean(self._captured, axis=0)
            if np.linalg.matrix_rank(mean - mean.mean(axis=0), tol=1e-6) < 2:
                self._captured.clear()
                return self._invalid(stamp, 'captured markers are collinear; capturing again')
            self.template = mean - mean.mean(axis=0)
        return self._invalid(stamp, f'capturing the marker template ({len(self._captured)}/'
                                    f'{self.config.capture_frames} complete frames, robot at rest)')

    def is_stale(self, now: float, timeout: float) -> bool:
        """No valid pose within ``timeout`` s before ``now`` (same clock as the stamps)."""
        return self.last_valid_stamp is None or now - self.last_valid_stamp > timeout
