"""The paper's three fault modes (Section V-C) and their schedule in simulated time.

- TUBE_BLOCKED (mode 1): segment i's air tube is blocked; its chamber no
  longer exchanges air, whatever u_i (every flow of the chamber, leak
  included, is scaled by 1 - magnitude; magnitude 1 = fully blocked).
- SEGMENT_STUCK (mode 2): an external restraint (a hand, a clamp) grips
  segment i's outer surface over its upper two thirds and holds it where it
  was at the onset: springs of total stiffness magnitude * `STUCK_STIFFNESS`
  pull the gripped surface nodes to their onset positions.
- SUPPLY_OVERVOLTAGE (mode 3): the pumps' supply voltage is raised by the
  factor k = magnitude (default 1.5, +50 %), every pump's flow and stall
  pressure with it (`softfd_sim.pneumatics`).

Type codes and segment conventions are those of softfd_msgs/Fault.msg.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import IntEnum

import numpy as np

SEGMENT_ALL = 255
STUCK_STIFFNESS = 2.0e6      # N/m, total over the gripped nodes: ~400x the trunk's axial stiffness


class FaultType(IntEnum):
    NONE = 0
    TUBE_BLOCKED = 1
    SEGMENT_STUCK = 2
    SUPPLY_OVERVOLTAGE = 3

    @classmethod
    def parse(cls, value) -> 'FaultType':
        """From a code (1) or a name ('tube_blocked')."""
        try:
            return cls[value.upper()] if isinstance(value, str) else cls(int(value))
        except (KeyError, ValueError):
            names = ', '.join(t.name.lower() for t in cls if t != cls.NONE)
            raise ValueError(f'unknown fault type {value!r}; expected one of {names}') from None


DEFAULT_MAGNITUDE = {FaultType.TUBE_BLOCKED: 1.0, FaultType.SEGMENT_STUCK: 1.0,
                     FaultType.SUPPLY_OVERVOLTAGE: 1.5}


@dataclass(frozen=True)
class Fault:
    """One fault: type, segment (0-2, or SEGMENT_ALL), magnitude (0: the default), onset (s, sim time)."""

    type: FaultType
    segment: int = SEGMENT_ALL
    magnitude: float = 0.0
    onset: float = 0.0

    def validated(self) -> 'Fault':
        """This fault with its default magnitude filled in; ValueError if it makes no sense."""
        kind = FaultType.parse(self.type)
        if kind == FaultType.NONE:
            raise ValueError('fault type NONE cannot be injected')
        magnitude = float(self.magnitude) or DEFAULT_MAGNITUDE[kind]
        if not np.isfinite(magnitude) or not np.isfinite(self.onset) or self.onset < 0:
            raise ValueError(f'fault magnitude and onset must be finite, onset >= 0: {self}')
        if kind == FaultType.SUPPLY_OVERVOLTAGE:
            if self.segment not in (SEGMENT_ALL, 0, 1, 2):
                raise ValueError(f'segment must be 0, 1, 2 or {SEGMENT_ALL}, got {self.segment}')
            if not 0 < magnitude <= 3:
                raise ValueError(f'supply voltage factor must be in (0, 3], got {magnitude}')
            return replace(self, type=kind, segment=SEGMENT_ALL, magnitude=magnitude)
        if self.segment not in (0, 1, 2):
            raise ValueError(f'{kind.name.lower()} needs segment 0, 1 or 2, got {self.segment}')
        if not 0 < magnitude <= 1:
            raise ValueError(f'{kind.name.lower()} magnitude must be in (0, 1], got {magnitude}')
        return replace(self, type=kind, magnitude=magnitude)


FAULT_KEYS = {'type', 'segment', 'magnitude', 'at'}


def parse_faults(entries, where: str = 'faults') -> list[Fault]:
    """Validated faults from the scenario-file list ``[{type, segment, magnitude, at}, ...]``.

    ``type`` a name (tube_blocked, segment_stuck, supply_overvoltage) or code;
    ``segment`` 0-2 or ``all`` (default all); ``magnitude`` (default: the
    mode's, `DEFAULT_MAGNITUDE`); ``at`` the onset, s of sim time (required).
    ValueError names the entry and key that is wrong.
    """
    if entries is None:
        return []
    if not isinstance(entries, list):
        raise ValueError(f'{where} must be a list, got {type(entries).__name__}')
    faults = []
    for k, entry in enumerate(entries):
        here = f'{where}[{k}]'
        if not isinstance(entry, dict):
            raise ValueError(f'{here} must be a mapping with keys {sorted(FAULT_KEYS)}')
        unknown = sorted(set(entry) - FAULT_KEYS)
        if unknown:
            raise ValueError(f'{here}: unknown key(s) {", ".join(unknown)} (allowed: {", ".join(sorted(FAULT_KEYS))})')
        if 'type' not in entry or 'at' not in entry:
            raise ValueError(f'{here}: needs type and at')
        segment = entry.get('segment', 'all')
        segment = SEGMENT_ALL if segment == 'all' else segment
        try:
            fault = Fault(FaultType.parse(entry['type']), int(segment), float(entry.get('magnitude', 0.0)),
                          float(entry['at'])).validated()
        except (ValueError, TypeError) as exc:
            raise ValueError(f'{here}: {exc}') from None
        faults.append(fault)
    return faults


class FaultSchedule:
    """Scheduled and active faults; `advance` activates those whose onset has come."""

    def __init__(self):
        self.pending: list[Fault] = []
        self.active: list[Fault] = []

    def inject(self, fault: Fault, now: float) -> Fault:
        """Schedule a fault (onset 0 or past: now). Returns the validated fault."""
        fault = fault.validated()
        if fault.onset <= now:
            fault = replace(fault, onset=now)
        self.pending.append(fault)
        self.pending.sort(key=lambda f: f.onset)
        return fault

    def clear(self, kind=FaultType.NONE, segment: int = SEGMENT_ALL) -> list[Fault]:
        """Remove pending and active faults of a type (NONE: all) on a segment (SEGMENT_ALL: all)."""
        kind = FaultType.parse(kind)

        def matches(f):
            return (kind == FaultType.NONE or f.type == kind) and (
                segment == SEGMENT_ALL or f.segment in (segment, SEGMENT_ALL))
        removed = [f for f in self.pending + self.active if matches(f)]
        self.pending = [f for f in self.pending if not matches(f)]
        self.active = [f for f in self.active if not matches(f)]
        return removed

    def advance(self, now: float) -> list[Fault]:
        """Activate every pending fault with onset <= now; returns those activated."""
        started = [f for f in self.pending if f.onset <= now + 1e-12]
        if started:
            self.pending = self.pending[len(started):]
            self.active.extend(started)
        return started

    def supply_factor(self) -> float:
        """Pump supply voltage factor (the largest active overvoltage, 1 if none)."""
        factors = [f.magnitude for f in self.active if f.type == FaultType.SUPPLY_OVERVOLTAGE]
        return max(factors) if factors else 1.0

    def blocked(self) -> np.ndarray:
        """(3,) blocked fraction of each segment's tube."""
        out = np.zeros(3)
        for f in self.active:
            if f.type == FaultType.TUBE_BLOCKED:
                out[f.segment] = max(out[f.segment], f.magnitude)
        return out

    def stuck(self) -> dict[int, Fault]:
        """Active SEGMENT_STUCK faults by segment."""
        return {f.segment: f for f in self.active if f.type == FaultType.SEGMENT_STUCK}
