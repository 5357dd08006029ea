"""The lossy link (issue #18): its drop rate, delay and jitter are the configured ones, it keeps order unless
told not to, a run repeats with its seed, and a link that would deliver before sending is refused."""

import numpy as np
import pytest

from softfd_sim.network_link import LinkConfig, LossyLink

N = 20000
RATE = 100.0   # messages per s: the markers' rate


def through(config: LinkConfig, n: int = N) -> tuple[np.ndarray, list, LossyLink]:
    """Send n numbered messages at RATE; (send times, [(delivery time, message)], link)."""
    link, t = LossyLink(config), np.arange(n) / RATE
    delivered = []
    for k, tk in enumerate(t):
        link.send(tk, k)
        delivered += [(tk, m) for m in link.due(tk)]
    end = t[-1] + config.delay + config.jitter
    delivered += [(end, m) for m in link.due(end)]
    return t, delivered, link


@pytest.mark.parametrize('rate', [0.01, 0.05])
def test_the_drop_rate_is_the_configured_one(rate):
    _, delivered, link = through(LinkConfig(drop_rate=rate, seed=3))
    sigma = np.sqrt(rate * (1 - rate) / N)                          # binomial standard deviation of the fraction
    assert abs(link.counters.dropped / N - rate) < 5 * sigma
    assert link.counters.delivered == len(delivered) == N - link.counters.dropped and link.in_flight == 0


def test_delays_lie_in_the_jitter_band_and_average_the_delay():
    c = LinkConfig(delay=0.015, jitter=0.010, keep_order=False, seed=1)
    link, due = LossyLink(c), []
    for k in range(N):
        due.append(link.send(k / RATE, k) - k / RATE)
    due = np.array(due)
    assert due.min() >= c.delay - c.jitter - 1e-12 and due.max() <= c.delay + c.jitter + 1e-12
    assert abs(due.mean() - c.delay) < 5 * (2 * c.jitter / np.sqrt(12)) / np.sqrt(N)   # uniform's standard error
    assert np.std(due) == pytest.approx(2 * c.jitter / np.sqrt(12), rel=0.03)


def test_in_order_by_default_and_reordered_only_when_allowed():
    # jitter 20 ms against 10 ms between messages: without the order rule, neighbours swap often
    _, delivered, link = through(LinkConfig(drop_rate=0.05, delay=0.02, jitter=0.02, seed=2))
    messages = [m for _, m in delivered]
    assert messages == sorted(messages) and link.counters.reordered == 0
    _, delivered, link = through(LinkConfig(drop_rate=0.05, delay=0.02, jitter=0.02, keep_order=False, seed=2))
    messages = [m for _, m in delivered]
    assert messages != sorted(messages) and link.counters.reordered > 0.05 * N
    assert sorted(messages) == sorted(set(messages))                # nothing delivered twice


def test_nothing_is_delivered_early():
    t, delivered, _ = through(LinkConfig(delay=0.01, jitter=0.005, seed=4))
    assert all(at >= t[m] + 0.005 - 1e-12 for at, m in delivered)


def test_a_seed_repeats_a_run():
    runs = [[m for _, m in through(LinkConfig(drop_rate=0.05, delay=0.02, jitter=0.02, keep_order=False, seed=9),
                                   2000)[1]] for _ in range(2)]
    assert runs[0] == runs[1]


@pytest.mark.parametrize('kwargs, match', [
    ({'drop_rate': 1.0}, r'drop_rate must be in \[0, 1\)'),
    ({'drop_rate': -0.1}, r'drop_rate must be in \[0, 1\)'),
    ({'delay': 0.005, 'jitter': 0.01}, 'jitter <= delay'),
    ({'delay': -0.001}, 'delay >= 0')])
def test_impossible_links_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LinkConfig(**kwargs)
