"""``train_bank``: a folder of labelled bags -> a model bank, one constant RBF model per fault mode (issue #16).

    train_bank bags/faults --basis basis.npz --healthy model.npz --output bank/

Reads ``labels.yaml`` in the folder (`softfd_identify.model_bank`: which fault each bag recorded), trains
one model per mode with `train`'s trainer and parameters (the same options; every mode alike), and
writes the bank: one model file per mode, its mode in its metadata. The healthy model is trained from
the bags labelled ``none`` or, with ``--healthy``, is the given model (the detector's own, so that the
bank's healthy observer is the detector's). Nothing is written if anything fails.
"""

from __future__ import annotations

import argparse
import sys

from softfd_identify.model import ConstantModel
from softfd_identify.model_bank import HEALTHY, ModelBank, mode_name, read_labels
from softfd_identify.pod import PODBasis
from softfd_identify.train import add_training_options, config_from, fit
from softfd_sim.npz_io import FileFormatError


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog='train_bank', description=__doc__.splitlines()[0])
    p.add_argument('folder', help='folder of bags with labels.yaml')
    p.add_argument('--output', required=True, help='folder for the bank (one model file per mode)')
    p.add_argument('--healthy', help='the healthy model file (default: trained from the bags labelled none)')
    add_training_options(p)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        basis = PODBasis.load(args.basis)
        config = config_from(args, basis)
        labelled = read_labels(args.folder)
        entries = []
        if args.healthy:
            labelled.pop(HEALTHY, None)
            healthy = ConstantModel.load(args.healthy)
            if healthy.basis_id != basis.basis_id:
                raise ValueError(f'{args.healthy} is on another POD basis than {args.basis}')
            entries.append((HEALTHY, healthy))
        elif HEALTHY not in labelled:
            raise ValueError('no bag labelled none and no --healthy model: the bank needs the healthy model')
        for m, bags in sorted(labelled.items(), key=lambda item: mode_name(item[0])):
            _, model = fit(bags, basis, args.basis, config, args.threads, desc=mode_name(m), coverage=False)
            entries.append((m, model))
            print(f'train_bank: {mode_name(m)} from {len(bags)} bag(s), {len(model.nodes)} nodes stored', flush=True)
        bank = ModelBank(entries)
    except (ValueError, FileNotFoundError, FileFormatError) as exc:
        print(f'train_bank: {exc}', file=sys.stderr)
        return 2
    for name, model_id in bank.save(args.output).items():
        print(f'wrote {args.output}/{name} (model {model_id[:12]})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
