"""Gaps and lost samples from stamps alone, at whatever rate the stream runs."""

import numpy as np
import pytest

from softfd_monitor.stream_gaps import StreamGaps


@pytest.mark.parametrize('rate', [100.0, 240.0])
def test_lost_samples_are_counted_from_the_nominal_period(rate):
    rng = np.random.default_rng(0)
    t = np.arange(2000) / rate + rng.uniform(-0.1, 0.1, 2000) / rate     # 10 % jitter: no gap
    keep = np.ones(2000, bool)
    keep[500:503] = False                                                # 3 lost
    keep[1200:1300] = False                                              # 100 lost
    keep[1500] = False                                                   # 1 lost
    g = StreamGaps()
    ends = [g.add(x) for x in t[keep]]
    assert g.period == pytest.approx(1 / rate, rel=0.02)
    # each gap's count is its spacing over the estimated period: exact for the short gaps, and within the
    # period estimate's 2 % (+-2 samples) for the 100-sample one
    assert g.gaps == 3 and abs(g.samples_lost - 104) <= 2
    assert g.longest == pytest.approx(101 / rate, rel=0.05) and sum(e > 0 for e in ends) == 3


def test_nothing_is_judged_before_the_period_is_known_and_a_restart_keeps_the_counts():
    g = StreamGaps(min_history=8)
    for x in (0.0, 0.5, 0.51):                     # a long first spacing is not yet a gap
        g.add(x)
    assert g.gaps == 0 and g.period is None
    for k in range(10):
        g.add(0.52 + 0.01 * k)
    g.add(1.0)
    assert g.gaps == 1
    g.restart()
    g.add(5.0)                                     # after a restart the first stamp starts afresh
    assert g.gaps == 1 and g.as_dict()['samples_lost'] == round((1.0 - 0.61) / 0.01) - 1


def test_a_stamp_not_after_the_last_is_no_part_of_the_stream():
    g = StreamGaps()
    for k in range(20):
        g.add(0.01 * k)
    assert g.add(0.05) == 0.0 and g.add(0.19) == 0.0          # out of order, duplicate: ignored
    assert g.add(0.20) == 0.0 and g.gaps == 0 and g.period == pytest.approx(0.01)
    assert g.add(0.23) == pytest.approx(0.03) and g.samples_lost == 2
