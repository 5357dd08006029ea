"""calibrate_thresholds from healthy bags: thresholds = margin x the largest healthy FD signal after warm-up."""

import json

import numpy as np
import pytest
import yaml

from softfd_identify import training_data
from softfd_monitor import calibrate
from softfd_monitor.fault_detector import DetectorConfig
from test_fault_detector import zero_model


def healthy_bag(path, amplitude):
    """y oscillating slowly: with zero weights the observer lags it by a known amount."""
    t = np.arange(0.0, 8.0, 0.01)
    y = np.zeros((len(t), 6))
    y[:, 0] = amplitude * np.sin(t)
    training_data.write_bag(path, [0.0], [[0.0, 0.0, 0.0]], t, y)
    return t, y


def test_thresholds_are_the_margin_over_the_healthy_peak_after_warmup(tmp_path):
    model = zero_model()
    model.save(tmp_path / 'model.npz')
    healthy_bag(tmp_path / 'a', 1e-3)
    healthy_bag(tmp_path / 'b', 2e-3)
    out = tmp_path / 'thresholds.yaml'
    assert calibrate.main([str(tmp_path / 'model.npz'), str(tmp_path / 'a'), str(tmp_path / 'b'), '--margin', '2',
                           '--warmup', '4', '--output', str(out), '--json', str(tmp_path / 'r.json')]) == 0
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
    assert calibrate.main([str(tmp_path / 'model.npz'), str(tmp_path / 'a'), '--warmup', '100',
                           '--output', str(out)]) == 2
    assert 'no longer than the warm-up' in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(ValueError):
        calibrate.calibrate(zero_model(), [], DetectorConfig(), 1.5)
