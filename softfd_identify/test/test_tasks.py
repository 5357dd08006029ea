"""The task envelope: the training repertoire spans it, drawn tasks lie in it, the file is checked."""

import numpy as np
import pytest

from softfd_identify.tasks import KINDS, TaskEnvelope, default_envelope_path, hold, orbit, steps


@pytest.fixture(scope='module')
def envelope():
    return TaskEnvelope.from_yaml(default_envelope_path())


def commands(task, duration=60.0, dt=0.05):
    program = task.input_program()
    return np.array([program(t) for t in np.arange(0.0, duration, dt)])


def test_the_training_repertoire_has_every_kind_inside_the_envelope_and_spans_its_periods(envelope):
    tasks = envelope.training()
    assert len(tasks) >= 6 and {t.kind for t in tasks} == set(KINDS)
    assert all(envelope.contains(t) for t in tasks)
    periods = [t.parameters['period'] for t in tasks if t.kind == 'orbit']
    amplitudes = [t.parameters['amplitude'] for t in tasks if t.kind == 'orbit']
    assert min(periods) == envelope.period[0] and max(periods) == envelope.period[1]
    assert min(amplitudes) == envelope.amplitude[0] and max(amplitudes) == envelope.amplitude[1]
    assert len({t.name for t in tasks}) == len(tasks)


def test_an_orbit_reaches_its_amplitude_without_clipping_and_repeats_with_its_period():
    task = orbit('o', 8.0, 0.8, 0.5, 0.2)                       # the demo's input
    u = commands(task, 16.0, 0.01)
    peak = np.abs(u - 0.2).max()
    assert 0.95 * 0.8 < peak <= 0.8 and np.abs(u).max() <= 1.0    # the two terms' peaks nearly meet
    np.testing.assert_allclose(u[:800], u[800:1600], atol=1e-9)   # period 8 s
    t = 1.3                                                        # the module docstring's formula
    expected = 0.2 + 0.4 * np.sin(4 * np.pi * t / 8 + np.array([0, 2.0944, 4.1888])) + 0.4 * np.sin(2 * np.pi * t / 8)
    np.testing.assert_allclose(task.input_program()(t), expected, atol=1e-6)


def test_drawn_tasks_are_reproducible_lie_in_the_envelope_and_every_kind_is_drawn(envelope):
    drawn = [envelope.draw(np.random.default_rng(seed)) for seed in range(300)]
    assert all(envelope.contains(t) for t in drawn)
    assert {t.kind for t in drawn} == set(KINDS)
    share = np.mean([t.kind == 'orbit' for t in drawn])
    assert abs(share - envelope.weights[0] / sum(envelope.weights)) < 0.1
    again = envelope.draw(np.random.default_rng(17))
    assert again.program == drawn[17].program
    for t in drawn[:40]:                                           # commands within the actuator range
        assert np.abs(commands(t, 30.0, 0.1)).max() <= 1.0


def test_a_step_sequence_holds_each_level_for_its_time_and_repeats():
    task = steps('s', [[0.5, 0, 0], [0, -0.5, 0]], [2.0, 3.0], 20.0)
    program = task.input_program()
    np.testing.assert_allclose(program(1.9), [0.5, 0, 0])
    np.testing.assert_allclose(program(2.1), [0, -0.5, 0])
    np.testing.assert_allclose(program(5.1), [0.5, 0, 0])          # period 5 s
    assert task.period == 5.0
    np.testing.assert_allclose(hold('h', 0.3).input_program()(12.0), [0.3] * 3)


def test_the_tasks_outside_are_not_in_the_envelope(envelope):
    assert not any(envelope.contains(t) for t in envelope.outside())


@pytest.mark.parametrize('doc, message', [
    ({'period': [16.0, 4.0]}, 'period: need finite low <= high'),
    ({'periods': [4.0, 16.0]}, 'unknown key(s) periods'),
    ({'amplitude': [0.3, 1.5]}, 'amplitudes in (0, 1]'),
    ({'weights': [1.0, 0.0]}, 'weights: 3 numbers'),
    ({'hold': 3.0}, 'hold must be a list of numbers'),
])
def test_a_wrong_envelope_is_refused_naming_the_key(doc, message):
    with pytest.raises(ValueError, match=message.replace('(', r'\(').replace(')', r'\)')):
        TaskEnvelope.from_mapping(doc, 'envelope.yaml')
