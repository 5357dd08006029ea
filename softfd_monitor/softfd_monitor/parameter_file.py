"""ROS 2 parameter files: the YAML a node reads with ``--ros-args --params-file FILE``.

    <node or /**>:
      ros__parameters:
        name: value

`read_parameters` gives what such a file sets for one node (its ``/**`` entry, then its own, which
wins, as rcl applies them); `write_parameters` writes one node's section. No rclpy: the offline tools
(calibrate_thresholds, the demo, the benches) read and write the files fd_monitor and mocap_state run
with.
"""

from __future__ import annotations

from pathlib import Path

import yaml


def read_parameters(path: Path, node: str) -> dict:
    """The ros__parameters ``path`` gives ``node`` (``/**``, then ``node`` or ``/node``; a later entry wins).

    ValueError if the file sets none for it; yaml.YAMLError if it is not YAML."""
    doc = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(doc, dict):
        raise ValueError(f'{path}: not a ROS parameter file (a mapping of node names at the top)')
    entries = [doc[k]['ros__parameters'] for k in ('/**', node, f'/{node}')
               if isinstance(doc.get(k), dict) and isinstance(doc[k].get('ros__parameters'), dict)]
    if not entries:
        raise ValueError(f'{path}: no ros__parameters for {node}')
    return {k: v for entry in entries for k, v in entry.items()}


def write_parameters(path: Path, node: str, parameters: dict, header: str = '') -> Path:
    """Write ``parameters`` as ``node``'s section of a parameter file at ``path``, after the comment
    lines of ``header`` (each line gets its ``#``); returns ``path``."""
    comments = ''.join(f'# {line}\n' for line in header.splitlines())
    Path(path).write_text(comments + yaml.safe_dump({node: {'ros__parameters': parameters}}, sort_keys=False))
    return Path(path)
