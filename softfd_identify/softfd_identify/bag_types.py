"""The softfd message types for rosbag2 files, read from the project's .msg files.

Bags are written and read with the pure-Python ``rosbags`` library (there is
no rosbag2_py here). Its type store is built at run time from the ``.msg``
files that ``softfd_msgs`` installs under ``share/softfd_msgs/msg``, on top of
the ROS 2 Jazzy standard types, so the bag tools use exactly the definitions
the nodes were built from: one source of truth for the message contract.
"""

from __future__ import annotations

from pathlib import Path

from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosbags.typesys.store import Typestore

MSG_PACKAGE = 'softfd_msgs'


def msg_directory() -> Path:
    """Return the folder holding the installed ``softfd_msgs`` ``.msg`` files.

    Raises
    ------
    FileNotFoundError
        If ``softfd_msgs`` is not on the ament index (workspace not sourced).
    """
    from ament_index_python.packages import (PackageNotFoundError,
                                             get_package_share_directory)
    try:
        share = Path(get_package_share_directory(MSG_PACKAGE))
    except PackageNotFoundError as exc:
        raise FileNotFoundError(
            f'package {MSG_PACKAGE!r} is not on the ament index: build the workspace '
            'and source install/setup.bash (or pass the .msg folder explicitly)') from exc
    return share / 'msg'


def load_definitions(directory: str | Path | None = None) -> dict[str, str]:
    """Read every ``.msg`` file of ``softfd_msgs``.

    Parameters
    ----------
    directory : path, optional
        Folder of ``.msg`` files; default: the installed package's (`msg_directory`).

    Returns
    -------
    dict
        ``{'softfd_msgs/msg/<Name>': definition text}``, sorted by name.
    """
    folder = Path(directory) if directory is not None else msg_directory()
    files = sorted(folder.glob('*.msg'))
    if not files:
        raise FileNotFoundError(f'no .msg files in {folder}')
    return {f'{MSG_PACKAGE}/msg/{path.stem}': path.read_text(encoding='utf-8') for path in files}


def make_typestore(directory: str | Path | None = None) -> Typestore:
    """Return a ROS 2 Jazzy type store with every softfd message type registered.

    Raises
    ------
    ValueError
        If a definition does not parse, naming the message type.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in load_definitions(directory).items():
        try:
            types.update(get_types_from_msg(text, name))
        except Exception as exc:  # rosbags raises several parser error types
            raise ValueError(f'cannot parse message definition {name}: {exc}') from exc
    store.register(types)
    return store


def message_class(type_name: str):
    """The generated ROS Python class of a bag type name 'pkg/msg/Name' (ImportError/AttributeError if none)."""
    import importlib
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)
