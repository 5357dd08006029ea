"""A lossy, late network link: messages dropped at a rate, delivered after a delay with jitter (issue #18).

Stands in for a Wi-Fi hop between two hosts (the kernels here have no netem). Each message sent at
time t is lost with probability ``drop_rate``; otherwise it is delivered at

    t + delay + e,    e ~ U(-jitter, +jitter),    0 <= jitter <= delay,

so no message arrives before it was sent. With ``keep_order`` (the default: one 802.11 flow is
delivered in order, late packets bunch up behind a slow one) a message is never delivered before the
one sent ahead of it, i.e. its delivery time is max(its own, the previous one's); without it the link
may reorder. Times in s of whatever clock the caller uses (the relay node: its ROS clock, sim time
in a scenario). The draws come from one seeded generator: a run is repeatable.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class LinkConfig:
    """drop_rate: probability in [0, 1) that a message is lost; delay, jitter: s; seed of the draws."""

    drop_rate: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    keep_order: bool = True
    seed: int = 0

    def __post_init__(self):
        if not 0.0 <= self.drop_rate < 1.0:
            raise ValueError(f'drop_rate must be in [0, 1), got {self.drop_rate!r}')
        if not (self.delay >= 0.0 and 0.0 <= self.jitter <= self.delay):
            raise ValueError(f'need delay >= 0 and 0 <= jitter <= delay (a message cannot arrive before it '
                             f'was sent), got delay {self.delay!r}, jitter {self.jitter!r}')


@dataclass
class LinkCounters:
    sent: int = 0
    dropped: int = 0
    delivered: int = 0
    reordered: int = 0      # delivered before a message sent ahead of it (keep_order False only)


@dataclass(order=True)
class _Pending:
    due: float
    seq: int
    message: Any = field(compare=False)


class LossyLink:
    """`send` messages in, take the ones due with `due`; `counters` says what happened to them."""

    def __init__(self, config: LinkConfig = LinkConfig()):
        self.config = config
        self.counters = LinkCounters()
        self._rng = np.random.default_rng(config.seed)
        self._pending: list[_Pending] = []
        self._last_due = -np.inf
        self._seq = 0
        self._delivered_seq = -1

    def send(self, t: float, message) -> float | None:
        """Hand ``message`` to the link at time ``t``; its delivery time, or None if it is lost."""
        c = self.config
        self.counters.sent += 1
        lost, e = self._rng.random() < c.drop_rate, self._rng.uniform(-c.jitter, c.jitter)
        if lost:
            self.counters.dropped += 1
            return None
        due = t + c.delay + e
        if c.keep_order:
            due = max(due, self._last_due)
            self._last_due = due
        heapq.heappush(self._pending, _Pending(due, self._seq, message))
        self._seq += 1
        return due

    def due(self, t: float) -> list:
        """The messages whose delivery time is <= ``t``, in delivery order (ties: in sending order)."""
        out = []
        while self._pending and self._pending[0].due <= t:
            p = heapq.heappop(self._pending)
            if p.seq < self._delivered_seq:
                self.counters.reordered += 1
            self._delivered_seq = max(self._delivered_seq, p.seq)
            out.append(p.message)
        self.counters.delivered += len(out)
        return out

    @property
    def in_flight(self) -> int:
        return len(self._pending)
