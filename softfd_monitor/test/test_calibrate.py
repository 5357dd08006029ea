"""calibrate_thresholds from healthy bags: the rate rule (Gumbel tail of block maxima, a stated false-alarm rate)
and the margin rule (margin x the largest healthy FD signal after warm-up)."""

import json

import numpy as np
import pytest
import yaml
from scipy import stats

from softfd_identify import training_data
from softfd_monitor import calibrate
from softfd_monitor.fault_detector import DetectorConfig
from test_fault_detector import zero_model


def healthy_bag(path, amplitude, duration=8.0, noise=0.0, seed=0):
    """y oscillating slowly: with zero weights the observer lags it by a known amount."""
    t = np.arange(0.0, duration, 0.01)
    y = np.zeros((len(t), 6))
    y[:, 0] = amplitude * np.sin(t) + np.random.default_rng(seed).normal(0, noise, len(t))
    training_data.write_bag(path, [0.0], [[0.0, 0.0, 0.0]], t, y)
    return t, y


def test_thresholds_are_the_margin_over_the_healthy_peak_after_warmup(tmp_path):
    model = zero_model()
    model.save(tmp_path / 'model.npz')
    healthy_bag(tmp_path / 'a', 1e-3)
    healthy_bag(tmp_path / 'b', 2e-3)
    out = tmp_path / 'thresholds.yaml'
    assert calibrate.main([str(tmp_path / 'model.npz'), str(tmp_path / 'a'), str(tmp_path / 'b'), '--rule', 'margin',
                           '--margin', '2', '--warmup', '4', '--observer-gain', '2', '--output', str(out), '--json', str(tmp_path / 'r.json')]) == 0
    params = yaml.safe_load(out.read_text())['fd_monitor']['ros__parameters']
    report = json.loads((tmp_path / 'r.json').read_text())
    # x_bar' = -2 (x_bar - y): the error of A sin t is (-s / (s + 2)) y, amplitude A / sqrt(5); the L1 norm
    # over T = 1.5 s of |A / sqrt(5) cos| peaks with the window centred on a crest: 2 sin(T / 2) / T of it
    peak = report['healthy_peak'][0]
    assert peak == pytest.approx(2e-3 / np.sqrt(5) * 2 * np.sin(0.75) / 1.5, rel=0.01)   # bag b, A = 2e-3
    assert params['thresholds'][0] == pytest.approx(2 * peak)
    assert params['thresholds'][1:] == [float('inf')] * 5             # channels that never moved: not used
    assert params['warmup'] == 4
    # leave one out: thresholds from bag b alone leave bag a a margin of 2 x 2 = 4; from a alone, b gets 1
    assert report['leave_one_out_margin'][0] == pytest.approx(1.0, rel=0.05)


def test_bad_inputs_exit_2_and_write_nothing(tmp_path, capsys):
    zero_model().save(tmp_path / 'model.npz')
    healthy_bag(tmp_path / 'a', 1e-3)
    out = tmp_path / 'thresholds.yaml'
    assert calibrate.main([str(tmp_path / 'model.npz'), str(tmp_path / 'a'), '--margin', '0.5',
                           '--output', str(out)]) == 2
    assert 'margin must be > 1' in capsys.readouterr().err
    assert calibrate.main([str(tmp_path / 'model.npz'), str(tmp_path / 'a'), '--warmup', '4',
                           '--output', str(out)]) == 2
    assert 'needs at least 10 blocks of 10 s' in capsys.readouterr().err       # 8 s of data, rate rule
    assert calibrate.main([str(tmp_path / 'model.npz'), str(tmp_path / 'a'), '--rule', 'margin', '--margin', '0.5',
                           '--output', str(out)]) == 2
    assert 'margin must be > 1' in capsys.readouterr().err
    assert calibrate.main([str(tmp_path / 'model.npz'), str(tmp_path / 'a'), '--warmup', '100',
                           '--output', str(out)]) == 2
    assert 'no longer than the warm-up' in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError):
        calibrate.calibrate(zero_model(), [], DetectorConfig(), 1.5)


def test_the_gumbel_tail_recovers_a_known_law_and_its_thresholds_give_the_target_rate():
    loc, scale, block = 1e-3, 1e-4, 10.0
    maxima = stats.gumbel_r.rvs(loc, scale, size=(400, 2), random_state=np.random.default_rng(1))
    maxima[:, 1] = 0.0                                          # a channel that never moved: unused
    tail = calibrate.GumbelTail(maxima, block)
    th = tail.thresholds(0.01)
    # one channel used: a block exceeds with probability 0.01 * 10 / 3600; the maximum-likelihood fit of 400
    # maxima puts the threshold (loc + 12.8 scale) within about 3 % (loc and scale errors ~ 5 % of scale)
    q = 0.01 * block / 3600
    assert th[0] == pytest.approx(stats.gumbel_r.isf(q, loc, scale), rel=0.1) and np.isinf(th[1])
    assert tail.rate(th) == pytest.approx(0.01, rel=1e-6)
    assert tail.rate([loc, np.inf]) == pytest.approx((1 - np.exp(-1)) * 3600 / block, rel=0.15)


@pytest.mark.slow
def test_the_rate_rule_on_bags_records_rule_data_and_predicted_rate(tmp_path):
    model = zero_model()
    model.save(tmp_path / 'model.npz')
    bags = []
    for k in range(3):
        healthy_bag(tmp_path / f'h{k}', 1e-3, duration=60.0, noise=2e-5, seed=k)
        bags.append(str(tmp_path / f'h{k}'))
    out, js = tmp_path / 'thresholds.yaml', tmp_path / 'r.json'
    assert calibrate.main([str(tmp_path / 'model.npz'), *bags, '--warmup', '4', '--false-alarm-rate', '0.01',
                           '--output', str(out), '--json', str(js)]) == 0
    report = json.loads(js.read_text())
    params = yaml.safe_load(out.read_text())['fd_monitor']['ros__parameters']
    assert report['rule'] == 'rate' and report['blocks'] == 15 and report['runs'] == 3     # 3 x 5 blocks of 10 s
    assert report['monitored_time'] == pytest.approx(3 * 56, abs=0.1)
    assert params['thresholds'][0] >= report['healthy_peak'][0] and params['thresholds'][1:] == [float('inf')] * 5
    assert report['predicted_rate_per_hour'] == pytest.approx(0.01, rel=1e-3) or \
        params['thresholds'][0] == report['healthy_peak'][0]     # (floored at the largest healthy value)
    margin = report['rules']['margin']
    assert margin['thresholds'][0] == pytest.approx(1.5 * report['healthy_peak'][0])
    assert margin['predicted_rate_per_hour'] > 0
    assert params['thresholds_note'].startswith('rate rule (0.01 false alarms/h targeted) on 3 healthy run(s), 168 s')
    assert 'predicted 0.01 false alarms/h' in out.read_text().splitlines()[0]
    assert len(report['leave_one_out_margin']) == 6
    config, info = calibrate.read_thresholds(out)      # what the benches and the demo's report replay with
    assert config.thresholds == tuple(params['thresholds']) and config.warmup == 4.0
    assert (config.window_length, config.observer_gain) == (DetectorConfig().window_length,
                                                            DetectorConfig().observer_gain)
    assert info.note == params['thresholds_note']
    assert info.block_length == report['block_length'] == 10.0
    assert info.predicted_rate_per_hour == report['predicted_rate_per_hour']


def test_a_file_that_is_not_a_thresholds_file_is_refused_by_name(tmp_path):
    path = tmp_path / 'mocap.yaml'
    path.write_text('mocap_state:\n  ros__parameters:\n    velocity_window: 0.2\n')
    with pytest.raises(ValueError, match='no ros__parameters for fd_monitor'):
        calibrate.read_thresholds(path)
    path.write_text('fd_monitor:\n  ros__parameters:\n    thresholds: [1, 1, 1, 1, 1, 1]\n')
    with pytest.raises(ValueError, match='not a thresholds file \\(no window_length, observer_gain, warmup'):
        calibrate.read_thresholds(path)
    path.write_text('- a list\n')
    with pytest.raises(ValueError, match='not a ROS parameter file'):
        calibrate.read_thresholds(path)


def test_task_patterns_get_thresholds_each_from_what_it_judged(tmp_path, capsys):
    from softfd_identify.task_patterns import TaskPatterns
    from test_fault_detector import pattern_model
    TaskPatterns([('rest', pattern_model([0, 0, 0])), ('push', pattern_model([0.5, 0, 0]))]).save(tmp_path / 'p')
    for name, u, amplitude in (('a', 0.0, 1e-3), ('b', 0.5, 2e-3)):
        t = np.arange(0.0, 12.0, 0.01)
        y = np.zeros((len(t), 6))
        y[:, 0] = amplitude * np.sin(t)
        training_data.write_bag(tmp_path / name, [0.0], [[u, 0.0, 0.0]], t, y)
    out = tmp_path / 'thresholds.yaml'
    args = ['--rule', 'margin', '--margin', '2', '--warmup', '4', '--observer-gain', '2', '--output', str(out),
            '--json', str(tmp_path / 'r.json')]
    assert calibrate.main([str(tmp_path / 'p'), str(tmp_path / 'a'), str(tmp_path / 'b'), *args]) == 0
    params = yaml.safe_load(out.read_text())['fd_monitor']['ros__parameters']
    report = json.loads((tmp_path / 'r.json').read_text())
    assert params['task_patterns'] == ['push', 'rest']
    # each bag judged by the pattern its commands recall: the peak of its own amplitude (the margin test's law)
    law = 2 * np.sin(0.75) / 1.5 / np.sqrt(5)
    assert report['patterns']['push']['healthy_peak'][0] == pytest.approx(2e-3 * law, rel=0.01)
    assert report['patterns']['rest']['healthy_peak'][0] == pytest.approx(1e-3 * law, rel=0.01)
    assert params['thresholds'] == pytest.approx([4e-3 * law] + [float('inf')] * 5 + [2e-3 * law] + [float('inf')] * 5,
                                                 rel=0.01)
    config, info = calibrate.read_thresholds(out)
    assert info.task_patterns == ('push', 'rest') and len(config.thresholds) == 12
    # a pattern no run recalls cannot be calibrated
    assert calibrate.main([str(tmp_path / 'p'), str(tmp_path / 'a'), *args]) == 2
    assert 'task pattern(s) push: no healthy run judged by them' in capsys.readouterr().err
