"""Input programs: the shared YAML schema, its formulas and its validation."""

import numpy as np
import pytest
import yaml

from softfd_sim.input_program import InputProgram

PAPER_LIKE = {'type': 'sine', 'amplitude': [0.6, 0.6, 0.6], 'offset': [0.0, 0.0, 0.0],
              'period': [8.0, 8.0, 8.0], 'phase': [0.0, 2.0944, 4.1888]}


def test_sine_follows_its_formula_and_is_periodic():
    p = InputProgram.from_mapping(PAPER_LIKE)
    t = 1.3
    np.testing.assert_allclose(p(t), 0.6 * np.sin(2 * np.pi * t / 8 + np.array([0, 2.0944, 4.1888])))
    np.testing.assert_allclose(p(t + 8.0), p(t), atol=1e-12)


def test_scalars_broadcast_and_output_is_clipped():
    p = InputProgram.from_mapping({'type': 'sine', 'amplitude': 0.9, 'offset': 0.5, 'period': 2.0})
    assert p(0.5).max() == 1.0          # 0.5 + 0.9 clipped
    np.testing.assert_allclose(p(0.0), [0.5, 0.5, 0.5])


def test_constant_and_steps():
    assert np.all(InputProgram.from_mapping({'type': 'constant', 'offset': [0.1, -0.2, 0]})(5.0) == [0.1, -0.2, 0])
    steps = InputProgram.from_mapping({'type': 'steps', 'steps': [{'at': 1.0, 'u': [0.5, 0, 0]},
                                                                    {'at': 2.0, 'u': [0, -1, 0]}]})
    np.testing.assert_array_equal(steps(0.5), [0, 0, 0])
    np.testing.assert_array_equal(steps(1.0), [0.5, 0, 0])
    np.testing.assert_array_equal(steps(7.0), [0, -1, 0])


def test_sines_sum_their_terms_and_a_common_term_moves_the_total():
    """Three sines 120 deg apart sum to a constant (the trunk's volume stays put); a common term at twice
    the frequency makes the sum oscillate with three times its amplitude, and the period stays 8 s."""
    circle = {'amplitude': 0.45, 'period': 8.0, 'phase': [0.0, 2 * np.pi / 3, 4 * np.pi / 3]}
    p = InputProgram.from_mapping({'type': 'sines', 'offset': 0.1, 'terms': [circle, {'amplitude': 0.3, 'period': 4.0}]})
    t = np.linspace(0.0, 8.0, 801)
    u = np.array([p(x) for x in t])
    expected = 0.1 + 0.45 * np.sin(2 * np.pi * t[:, None] / 8 + np.array(circle['phase'])) \
        + 0.3 * np.sin(2 * np.pi * t[:, None] / 4)
    np.testing.assert_allclose(u, expected, atol=1e-12)
    np.testing.assert_allclose(u.sum(axis=1), 0.3 + 0.9 * np.sin(2 * np.pi * t / 4), atol=1e-12)
    np.testing.assert_allclose(p(11.3), p(3.3), atol=1e-12)
    alone = InputProgram.from_mapping({'type': 'sines', 'terms': [circle]})
    assert np.ptp([alone(x).sum() for x in t]) < 1e-12


def test_a_sequence_runs_each_part_on_its_own_clock_and_the_last_goes_on():
    sine = {'type': 'sine', 'amplitude': 0.5, 'period': 4.0}
    seq = InputProgram.from_mapping({'type': 'sequence', 'parts': [
        {'duration': 10.0, 'input': {'type': 'constant', 'offset': [0.3, 0, 0]}}, {'duration': 5.0, 'input': sine}]})
    part = InputProgram.from_mapping(sine)
    np.testing.assert_allclose(seq(9.99), [0.3, 0, 0])
    for t in (10.0, 11.0, 14.9, 30.0):                    # the sine from its own t = 0 at 10 s, on past its duration
        np.testing.assert_allclose(seq(t), part(t - 10.0), atol=1e-15)


def test_chirp_sweeps_frequency():
    p = InputProgram.from_mapping({'type': 'chirp', 'amplitude': 1.0, 'period': 10.0, 'period_end': 1.0,
                                   'sweep_time': 20.0})
    t = np.linspace(0, 30, 30001)
    u = np.array([p(x)[0] for x in t])
    crossings = t[1:][np.diff(np.sign(u)) != 0]
    early, late = np.diff(crossings[:3]).mean(), np.diff(crossings[-5:]).mean()
    assert late == pytest.approx(0.5, rel=0.02)      # half of the final 1 s period
    assert early > 4 * late          # starts slow (10 s period)


def test_yaml_file_round_trip(tmp_path):
    path = tmp_path / 'program.yaml'
    path.write_text(yaml.safe_dump({'input': PAPER_LIKE}))
    np.testing.assert_allclose(InputProgram.from_yaml(path)(2.0), InputProgram.from_mapping(PAPER_LIKE)(2.0))


@pytest.mark.parametrize('spec, message', [
    ({'type': 'square'}, 'input.type must be one of'),
    ({**PAPER_LIKE, 'amplitdue': 1}, r'unknown key\(s\) for a sine input: input.amplitdue'),
    ({**PAPER_LIKE, 'period': [8, 8]}, 'input.period must be a number or a list of 3'),
    ({**PAPER_LIKE, 'period': [8, 0, 8]}, r'input.period must be > 0'),
    ({**PAPER_LIKE, 'amplitude': 1.5}, r'input.amplitude must lie in \[-1, 1\]'),
    ({**PAPER_LIKE, 'phase': [0, float('nan'), 0]}, 'input.phase must be finite'),
    ({'type': 'steps', 'steps': [{'at': 2, 'u': 0}, {'at': 1, 'u': 0}]}, 'increasing order'),
    ({'type': 'steps', 'steps': [{'at': 0, 'v': 0}]}, r'input.steps\[0\] must be a mapping'),
    ({'type': 'chirp', 'period': 2.0}, 'needs input.period_end and input.sweep_time'),
    ({'type': 'sines'}, 'needs input.terms'),
    ({'type': 'sines', 'terms': [{'amplitude': 0.5}]}, r'input.terms\[0\] must be a mapping with a period'),
    ({'type': 'sines', 'terms': [{'period': 4, 'phase': 0, 'offset': 1}]}, r'input.terms\[0\] must be a mapping'),
    ({'type': 'sines', 'terms': [{'period': 4}, {'period': [4, 2, 4]}]}, r'input.terms\[1\].period must be one number'),
    ({'type': 'sines', 'terms': [{'period': -4}]}, r'input.terms\[0\].period must be > 0'),
    ({'type': 'sines', 'terms': [{'period': 4, 'amplitude': [0, 2, 0]}]}, r'input.terms\[0\].amplitude must lie'),
    ({'type': 'sines', 'terms': [{'period': 4, 'phase': [0, 1]}]}, r'input.terms\[0\].phase must be a number or'),
    ({'type': 'sequence'}, 'needs input.parts'),
    ({'type': 'sequence', 'parts': [{'duration': 0, 'input': PAPER_LIKE}]}, r'input.parts\[0\].duration must be'),
    ({'type': 'sequence', 'parts': [{'input': PAPER_LIKE}]}, r'input.parts\[0\] must be a mapping with exactly'),
    ({'type': 'sequence', 'parts': [{'duration': 1, 'input': {'type': 'sine', 'period': 0}}]},
     r'input.parts\[0\]: input.period must be > 0'),
    ({'type': 'sequence', 'parts': [{'duration': 1, 'input': {'type': 'sequence', 'parts': []}}]},
     'a sequence cannot hold a sequence'),
])
def test_invalid_programs_are_rejected_naming_the_key(spec, message):
    with pytest.raises(ValueError, match=message):
        InputProgram.from_mapping(spec)


def test_missing_or_broken_files_are_reported(tmp_path):
    with pytest.raises(ValueError, match='no such file'):
        InputProgram.from_yaml(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('input: [unclosed')
    with pytest.raises(ValueError, match='not valid YAML'):
        InputProgram.from_yaml(bad)
    bad.write_text('program: {}')
    with pytest.raises(ValueError, match='top-level "input:"'):
        InputProgram.from_yaml(bad)
