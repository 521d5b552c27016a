"""Where the installed package's share files (config/) are, in a colcon install or a pip venv."""

from __future__ import annotations

from pathlib import Path
import sys

from rbla_ros.errors import ConfigError


def config_file(name: str) -> Path:
    """Path of ``config/<name>`` (a file, or the ``scenarios`` folder) as installed.

    Looks in the ament index (colcon install, or a venv once AMENT_PREFIX_PATH includes it),
    then in ``<sys.prefix>/share/rbla_ros`` (pip venv), then beside the source tree (a checkout).

    Raises:
        ConfigError: if no copy exists.

    """
    candidates: list[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
        try:
            candidates.append(Path(get_package_share_directory('rbla_ros')) / 'config' / name)
        except (PackageNotFoundError, OSError):  # not installed, or no AMENT_PREFIX_PATH
            pass
    except ImportError:
        pass
    candidates.append(Path(sys.prefix) / 'share' / 'rbla_ros' / 'config' / name)
    candidates.append(Path(__file__).resolve().parents[2] / 'config' / name)
    for path in candidates:
        if path.exists():
            return path
    raise ConfigError('params_file', f'config/{name} not found; looked in '
                      + ', '.join(str(p) for p in candidates))
