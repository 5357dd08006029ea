"""Deterministic learning on a known system (issue #6): the identifier learns f and g along the
recurrent orbit, W_bar converges, and the constant model predicts held-out data."""

import numpy as np
import pytest

import oscillator
from softfd_identify.evaluate import evaluate
from softfd_identify.identifier import IdentifierParams
from softfd_identify.model import ConstantModel
from softfd_identify.rbf_lattice import LatticeSpec
from softfd_identify.trainer import TrainConfig, Trainer

# The paper's network (the affine part: test_identifier), 15 nodes per dimension at width 0.15 (about
# the spacing), Gamma 10: the 2-D lattice is cheap, so it is made fine enough to resolve f and g well.
CONFIG = dict(lattice=LatticeSpec(2, 15, 0.15, 1e-6),
              identifier=IdentifierParams.paper(K=-2.0, gamma=10.0, sigma=1e-4))


@pytest.fixture(scope='module')
def training():
    data = oscillator.simulate(250.0)
    basis = oscillator.basis(data.x_r)
    trainer = Trainer(basis, TrainConfig(passes=4, average_passes=1, feedback='state', **CONFIG), threads=1).fit([data])
    return data, basis, trainer, trainer.model()


def rel_rms(estimate, truth):
    return np.sqrt(np.mean((estimate - truth) ** 2, axis=0)) / np.sqrt(np.mean(truth ** 2, axis=0))


def test_learns_f_and_g_along_the_orbit(training):
    data, _, _, model = training
    x = data.x_r[-5000::5]                                    # the last 50 s of the orbit
    fg = [model.f_g(xk) for xk in x]
    f_hat, g_hat = np.array([a for a, _ in fg]), np.array([b for _, b in fg])
    assert np.all(rel_rms(f_hat, oscillator.f(x)) < 0.08)    # measured 3.4 %, 5.6 %
    assert rel_rms(g_hat[:, 1, 0], oscillator.g(x)[:, 1, 0]) < 0.2      # measured 12 %
    assert np.sqrt(np.mean(g_hat[:, 0, 0] ** 2)) < 0.1        # true g1 = 0, |g2| ~ 1


def test_weights_converge(training):
    _, _, trainer, _ = training
    h = trainer.history.arrays()
    t = h['t_norm']
    last, before = t > t[-1] - 250.0, (t > t[-1] - 500.0) & (t <= t[-1] - 250.0)   # the last two passes
    for norm in (h['W1_norm'], h['W2_norm']):
        # pass means settle (measured 0.3 %); within a pass the weights breathe with u (about 4 %)
        assert abs(norm[last].mean() - norm[before].mean()) < 0.01 * norm[last].mean()
        assert np.ptp(norm[last]) < 0.15 * norm[last].mean()
    error = np.asarray(trainer.history.pass_error)
    assert np.all(error[-1] < 0.5 * error[0])                  # measured 0.35, 0.33 (pass 1 learns most)


def test_constant_model_predicts_held_out_data(training, tmp_path):
    _, basis, _, model = training
    model.save(tmp_path / 'model.npz')
    loaded = ConstantModel.load(tmp_path / 'model.npz')
    held_out = oscillator.simulate(60.0, x0=(0.5, -1.0), t0=1000.0).after(20.0)   # another start and phase
    result = evaluate(loaded, [held_out], gain=2.0, horizon=1.0)
    assert max(result['observer']['nrmse']) < 0.05
    assert max(result['open_loop']['nrmse']) < 0.1
    # a model that knows nothing is no better than the mean: the measure can fail
    blank = ConstantModel(loaded.spec, loaded.nodes, 0 * loaded.W1_bar, 0 * loaded.W2_bar, loaded.C_r,
                          loaded.y_ref, loaded.x_center, loaded.x_scale)
    assert max(evaluate(blank, [held_out], horizon=1.0)['open_loop']['nrmse']) > 0.3


def test_output_feedback_learns_from_y(training):
    data, basis, _, _ = training
    noisy = oscillator.simulate(250.0)
    noisy.x_r = None                                           # only y: the high-gain observer (17) estimates x
    trainer = Trainer(basis, TrainConfig(passes=4, average_passes=1, feedback='output', **CONFIG), threads=1).fit([noisy])
    model = trainer.model()
    x = data.x_r[-5000::5]
    u = data.u[-5000::5]
    fgu = np.array([f + g @ uk for (f, g), uk in zip((model.f_g(xk) for xk in x), u)])
    truth = oscillator.f(x) + oscillator.g(x)[..., 0] * u
    assert np.all(rel_rms(fgu, truth) < 0.1)
