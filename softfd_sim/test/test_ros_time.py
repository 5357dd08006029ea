"""Seconds <-> ROS stamps."""

from softfd_sim.ros_time import to_seconds, to_stamp


def test_round_trip_and_rounding_never_reaches_a_full_second():
    for s in (0.0, 0.01, 1.5, 12345.678901234, 2.9999999999):
        t = to_stamp(s)
        assert 0 <= t.nanosec < 1_000_000_000
        assert abs(to_seconds(t) - s) < 1e-9
    assert (to_stamp(0.01).sec, to_stamp(0.01).nanosec) == (0, 10_000_000)
