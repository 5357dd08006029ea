"""``train``: recorded runs -> constant RBF model file (deterministic learning, paper Section IV).

    train bags/training --basis basis.npz --output model.npz --passes 20 --plots plots/
    train bags/orbit_a --basis basis.npz --task orbit_a --output patterns/orbit_a.npz     (a task pattern)

Reads bags (``actuator_cmd``, ``end_effector``, and ``reduced_state`` for
state feedback) or snapshot files, runs the identifier over them for
``--passes`` passes (`trainer.Trainer`), writes the model (kind ``model``,
docs/file_formats.md) and, with ``--plots``, PNGs: x_hat against its NN
input over the last pass (Fig. 5), x_check against x_r when x_r was recorded
(Fig. 6), and the weight norms. Nothing is written if anything fails.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from softfd_identify import training_data
from softfd_identify.air_estimate import AirEstimate, default_air_path
from softfd_identify.identifier import IdentifierParams
from softfd_identify.pod import PODBasis
from softfd_identify.rbf_lattice import LatticeSpec
from softfd_identify.trainer import TrainConfig, Trainer
from softfd_sim.npz_io import FileFormatError
from tqdm import tqdm


def add_training_options(p: argparse.ArgumentParser) -> None:
    """The training parameters (`TrainConfig`, `IdentifierParams`, `LatticeSpec`), shared with train_bank."""
    d, di, dl = TrainConfig(), IdentifierParams(), LatticeSpec()
    p.add_argument('--basis', required=True, help='POD basis .npz (pod_basis)')
    p.add_argument('--feedback', choices=('output', 'state'), default=d.feedback,
                   help='output: high-gain observer on y (eqs. 17-18); state: x_r (eq. 15)')
    p.add_argument('--passes', type=int, default=d.passes, help='passes over the data')
    p.add_argument('--average-passes', type=int, default=d.average_passes,
                   help='last passes averaged into W_bar (eq. 16)')
    p.add_argument('--skip', type=float, default=d.skip, help='s dropped at the start of each record')
    p.add_argument('--observer-gain', type=float, default=d.observer_gain, help='K_h = -gain C_r^-1')
    p.add_argument('--n-per-dim', type=int, default=dl.n_per_dim)
    p.add_argument('--eta', type=float, default=dl.eta)
    p.add_argument('--cutoff', type=float, default=dl.cutoff, help='Gaussians below this are skipped')
    p.add_argument('--K', type=float, default=di.K)
    p.add_argument('--gamma', type=float, default=di.gamma)
    p.add_argument('--sigma', type=float, default=di.sigma)
    p.add_argument('--dt', type=float, default=di.dt, help='identifier step = resampling step, s')
    p.add_argument('--affine', action=argparse.BooleanOptionalAction, default=di.affine,
                   help='learn an affine part beside the RBF network: regressor [S(z); z; 1] (--no-affine: '
                        "the paper's S(z) alone)")
    p.add_argument('--threads', type=int, default=1,
                   help="threads sharing a step's active nodes (default 1; 0: every core, fastest on an idle machine)")


def config_from(args, basis: PODBasis) -> TrainConfig:
    return TrainConfig(passes=args.passes, average_passes=args.average_passes, skip=args.skip,
                       feedback=args.feedback, observer_gain=args.observer_gain,
                       lattice=LatticeSpec(basis.r, args.n_per_dim, args.eta, args.cutoff),
                       identifier=IdentifierParams(args.K, 1.0, args.gamma, args.sigma, args.dt, args.affine))


def fit(data: list, basis: PODBasis, basis_file, config: TrainConfig, threads: int, desc: str = 'train',
        metadata: dict | None = None, coverage: bool = True, air=None):
    """The trainer fitted on ``data`` (bag folders or snapshot files), with a progress bar, and its model
    (``metadata`` added to its own: the plant, the input envelope; with its coverage, its command histories
    holding the ``air`` estimate if given, unless ``coverage`` is false: `Trainer.model`)."""
    series = training_data.load(data, config.identifier.dt, use_state=True, basis=basis)
    trainer = Trainer(basis, config, threads=threads)
    steps = trainer.total_steps(series)
    start = time.monotonic()
    with tqdm(total=steps, desc=desc, unit='steps', mininterval=1.0) as progress:
        trainer.fit(series, progress)
    wall = time.monotonic() - start
    model = trainer.model({'sources': [str(p) for p in data], 'basis_file': str(basis_file),
                           'wall_time': wall, 'steps_per_s': steps / max(wall, 1e-9), **(metadata or {})},
                          coverage=coverage, air=air)
    return trainer, model


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog='train', description=__doc__.splitlines()[0])
    p.add_argument('data', nargs='+', help='bag folders or snapshot .npz files')
    p.add_argument('--output', required=True, help='model .npz to write')
    add_training_options(p)
    p.add_argument('--plots', help='folder for the PNG figures')
    p.add_argument('--plant', default='', help="the plant the bags were recorded on, as fd_monitor's plant parameter "
                                               'will name it (fem_sim: its /diagnostics plant_identity)')
    p.add_argument('--envelope', help='the task envelope YAML the bags\' tasks were drawn from (recorded in the model)')
    p.add_argument('--air', default=default_air_path(),
                   help="the pumps' and chambers' air parameters YAML (softfd_identify.air_estimate), which the "
                        "model's coverage runs on the commands (default: the demo plant's, config/air.yaml)")
    p.add_argument('--task', default='', help='the task the bags recorded, for a model that is one of a repertoire\'s '
                                              'task patterns (softfd_identify.task_patterns; write it into the '
                                              'patterns folder, on the repertoire\'s one --basis)')
    return p.parse_args(argv)


def provenance(args) -> dict:
    """The model's metadata on what it was trained for: ``plant``, ``input_envelope`` and ``task`` (if given)."""
    from softfd_identify.tasks import TaskEnvelope
    out = {'plant': args.plant, **({'task': args.task} if args.task else {})}
    if args.envelope:
        out['input_envelope'] = TaskEnvelope.from_yaml(args.envelope).as_dict()
    return out


def write_plots(trainer: Trainer, folder: Path) -> list[Path]:
    from softfd_identify import figures
    folder.mkdir(parents=True, exist_ok=True)
    h, cfg = trainer.history.arrays(), trainer.config
    fb = cfg.feedback
    written = [folder / 'identifier_tracking.png', folder / 'weight_norms.png']
    figures.tracking(h['t'], h['x'], h['x_hat'], written[0],
                     f'identifier ({"15" if fb == "state" else "18"}): ' + r'$\hat x$ against its NN input, last pass',
                     '$x_r$' if fb == 'state' else r'$\check x$', r'$\hat x$')
    t_avg = h['t_norm'][-1] * (cfg.passes - cfg.average_passes) / cfg.passes if len(h['t_norm']) else 0.0
    figures.weight_norms(h['t_norm'], h['W1_norm'], h['W2_norm'], t_avg, written[1])
    if fb == 'output' and h['x_r'] is not None:
        written.append(folder / 'observer_tracking.png')
        figures.tracking(h['t'], h['x_r'], h['x'], written[-1], r'high-gain observer (17): $\check x$ against $x_r$',
                         '$x_r$', r'$\check x$')
    return written


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        basis = PODBasis.load(args.basis)
        config = config_from(args, basis)
        air = AirEstimate.from_yaml(args.air)
        trainer, model = fit(args.data, basis, args.basis, config, args.threads, metadata=provenance(args), air=air)
    except (ValueError, FileNotFoundError, FileFormatError) as exc:
        print(f'train: {exc}', file=sys.stderr)
        return 2
    model_id = model.save(args.output)
    error = np.asarray(trainer.history.pass_error)
    used = trainer.series
    print(f'train: {len(used)} stretch(es) of data, {sum(s.duration for s in used):.1f} s x {config.passes} passes '
          f'in {model.metadata["wall_time"]:.1f} s ({model.metadata["steps_per_s"]:.0f} steps/s); '
          f'|x_hat - x| / x_scale first pass {np.mean(error[0] / basis.x_scale):.4f}, '
          f'last {np.mean(error[-1] / basis.x_scale):.4f}; {len(model.nodes)} nodes stored, '
          f'{int(np.count_nonzero(model.coverage.excitation >= model.coverage.e_min))} converged (learning '
          f'exponent >= {model.coverage.e_min:g})')
    print(f'wrote {args.output} (model {model_id[:12]})')
    if args.plots:
        for path in write_plots(trainer, Path(args.plots)):
            print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
