"""Conversions between seconds (float) and ROS time stamps (builtin_interfaces/Time)."""

from __future__ import annotations

import math

from builtin_interfaces.msg import Time


def to_stamp(seconds: float) -> Time:
    """A Time message for ``seconds`` (nanoseconds rounded, never 1e9)."""
    sec = math.floor(seconds)
    return Time(sec=int(sec), nanosec=min(int(round((seconds - sec) * 1e9)), 999_999_999))


def to_seconds(stamp) -> float:
    """Seconds of a Time message (or anything with sec and nanosec)."""
    return stamp.sec + stamp.nanosec * 1e-9
