"""Where the package's ``config/`` files are: in a checkout / editable install beside the
package, in an installed package (pip or colcon) under ``<prefix>/share/topo_spn/config``."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from topo_spn.errors import TopoSpnError


class ConfigNotFoundError(TopoSpnError, FileNotFoundError):
    """A packaged config file is missing (a broken install)."""


REPO_ROOT = Path(__file__).resolve().parents[1]  # a checkout or editable install


def install_prefixes() -> list[Path]:
    """Install prefixes to search for ``share/<package>``: this interpreter's (pip, venv),
    then each AMENT_PREFIX_PATH entry (a sourced ROS / colcon install)."""
    return [Path(sys.prefix)] + [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def package_config_dirs() -> list[Path]:
    """Candidate config folders, in order of preference."""
    return [REPO_ROOT / "config"] + [p / "share" / "topo_spn" / "config" for p in install_prefixes()]


def find_config(relative: str) -> Path:
    """The first existing ``<config dir>/relative``."""
    candidates = [d / relative for d in package_config_dirs()]
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise ConfigNotFoundError(f"config file {relative} not found; looked in " + ", ".join(str(c) for c in candidates))
