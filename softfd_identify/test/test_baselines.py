"""The baselines `evaluate` measures the learned model against: each recovers the system it can represent,
and every one is run through the same observer protocol."""

import numpy as np
import pytest

from softfd_identify import baselines
from softfd_identify.baselines import OutputObserver
from softfd_identify.evaluate import measures, table
from softfd_identify.training_data import Series

# a damped oscillator with a quadratic spring term, driven through two inputs, and a constant pull
A = np.array([[0.0, 1.0], [-4.0, -0.6]])
B = np.array([[0.0, 0.0], [1.0, 0.5]])
C = np.array([0.0, 0.2])


def f_true(y, u, quadratic):
    return A @ y + B @ u + C + np.array([0.0, quadratic * y[0] ** 2])


def simulate(duration, quadratic=0.0, dt=0.01, phase=0.0) -> Series:
    """RK4 with u held over each step; u two incommensurate sines (the orbit fills a region)."""
    t = dt * np.arange(int(round(duration / dt)))
    u = np.stack([np.sin(1.3 * t + phase), np.cos(2.9 * t + 2 * phase)], axis=1)
    y = np.zeros((len(t), 2))
    for k in range(len(t) - 1):
        rhs = lambda z: f_true(z, u[k], quadratic)
        k1 = rhs(y[k]); k2 = rhs(y[k] + dt / 2 * k1); k3 = rhs(y[k] + dt / 2 * k2); k4 = rhs(y[k] + dt * k3)
        y[k + 1] = y[k] + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return Series(t, u, y, source=f'oscillator q={quadratic}')


def max_error(f, quadratic, data):
    """Largest |f(y, u) - f_true(y, u)| over the samples of ``data``, relative to f_true's largest value."""
    err = [np.abs(f(y, u) - f_true(y, u, quadratic)).max() for y, u in zip(data.y[::10], data.u[::10])]
    scale = max(np.abs(f_true(y, u, quadratic)).max() for y, u in zip(data.y[::10], data.u[::10]))
    return max(err) / scale


def test_linear_least_squares_recovers_a_linear_system():
    train, held_out = simulate(60.0), simulate(20.0, phase=1.0)
    f = baselines.linear([train])
    # midpoint difference quotients of RK4 samples: error O(dt^2 w^3) ~ 1e-4 of the derivative's scale
    assert max_error(f, 0.0, held_out) < 1e-3
    np.testing.assert_allclose(f.theta[:2].T, A, atol=2e-3)
    np.testing.assert_allclose(f.theta[2:4].T, B, atol=2e-3)


def test_sindy_with_control_recovers_a_quadratic_term_the_linear_model_cannot():
    train, held_out = simulate(60.0, quadratic=0.8), simulate(20.0, quadratic=0.8, phase=1.0)
    assert max_error(baselines.sindy([train], degree=2, threshold=0.02, alpha=0.0), 0.8, held_out) < 0.02
    assert max_error(baselines.linear([train]), 0.8, held_out) > 0.05


def test_output_observer_follows_the_measurement_at_its_gain():
    """f = 0, y held at y*: y_bar - y* decays as exp(-gain t) (forward Euler in 10 ms sub-steps)."""
    obs = OutputObserver(baselines.persistence([simulate(1.0)]), gain=2.0)
    obs.reset([1.0, -1.0])
    obs.step(np.zeros(2), np.zeros(2), 1.0)
    np.testing.assert_allclose(obs.y_bar, np.array([1.0, -1.0]) * (1 - 0.02) ** 100, rtol=1e-12)
    with pytest.raises(ValueError, match='gain >= 0'):
        OutputObserver(lambda y, u: y, gain=-1.0)


def test_every_baseline_is_measured_by_the_same_protocol_and_the_true_structure_wins():
    train, held_out = simulate(60.0), simulate(30.0, phase=1.0)
    fitted = baselines.fit([train], ['linear', 'persistence'])
    spread = held_out.y.std(axis=0)
    result = {'channels': ['x', 'y'], **measures(lambda g: OutputObserver(fitted['linear'], g), [held_out],
                                                  2.0, 1.0, spread)}
    result['baselines'] = {'persistence': measures(lambda g: OutputObserver(fitted['persistence'], g), [held_out],
                                                   2.0, 1.0, spread)}
    # the exact f, run by forward Euler in 10 ms steps against RK4 data: ~ h |A|^2 T / 2 = 2 % over 1 s
    assert max(result['open_loop']['nrmse']) < 0.03
    assert min(result['baselines']['persistence']['open_loop']['nrmse']) > 0.2
    lines = table(result).splitlines()
    assert lines[0] == 'NRMSE, open loop, 1 s windows:'
    assert lines[4].startswith('| softfd identifier | ')
    assert lines[5].startswith('| persistence | ') and len(lines[5].split('|')) == 5


def test_a_diverging_prediction_is_reported_not_averaged():
    data = simulate(5.0)
    result = measures(lambda g: OutputObserver(lambda y, u: 1e3 * y ** 2 + 1.0, g), [data], 0.0, 5.0, data.y.std(axis=0))
    assert result['open_loop']['diverged'] and None in result['open_loop']['nrmse']
    assert 'diverged' in table({'channels': ['x', 'y'], **result})


def test_an_unknown_baseline_is_refused_by_name():
    with pytest.raises(ValueError, match=r"unknown baseline\(s\) \['arima'\]; known: linear, sindy_linear"):
        baselines.fit([simulate(1.0)], ['linear', 'arima'])
