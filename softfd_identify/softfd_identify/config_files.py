"""The package's shipped configuration files (``config/*.yaml``): the installed share's, else the source tree's."""

from __future__ import annotations

from pathlib import Path


def shipped_config(name: str) -> str:
    """The path of softfd_identify's ``config/<name>`` (installed, else in the source tree, as tests run it)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            return str(Path(get_package_share_directory('softfd_identify')) / 'config' / name)
        except (PackageNotFoundError, OSError):         # not installed, or no ROS environment
            pass
    except ImportError:
        pass
    return str(Path(__file__).resolve().parents[1] / 'config' / name)
