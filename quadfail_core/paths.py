"""Where quadfail's installed data (package.xml, config/, launch/, models/) lives.

``share_dir()`` tries, in this order, and returns the first that applies:

1. ``$QUADFAIL_SHARE`` if set: an explicit override (it must be a directory).
2. The source checkout: the folder above the ``quadfail_core`` package, when it
   holds ``package.xml`` and ``config/``. This module is imported from there
   when running in the repo, after ``pip install -e .`` (``make venv``) and
   after ``colcon build --symlink-install``. It is checked *before* the ament
   index so that code imported from a checkout always reads that checkout's
   config files, never a stale copy in whatever install tree
   ``AMENT_PREFIX_PATH`` happens to name.
3. The ament index, ``get_package_share_directory('quadfail')``, consulted only
   when step 2 does not apply. That is the ``colcon build`` case: the code is
   copied to ``install/lib/python3.X/site-packages``, the data to
   ``install/share/quadfail``, and sourcing the workspace (or setting
   ``AMENT_PREFIX_PATH``) makes it resolvable.
4. ``sys.prefix/share/quadfail``: a plain (non-editable) ``pip install .``
   puts setup.py's data_files there. (An editable install does not; it is
   covered by step 2.)

Otherwise ``FileNotFoundError`` is raised, naming every place tried.

Nothing from ROS is imported at module import time: ``ament_index_python`` is
imported lazily inside ``share_dir()``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE_NAME = "quadfail"
ENV_VAR = "QUADFAIL_SHARE"


def _source_root() -> Path | None:
    """The source checkout root if this module is imported from one, else None."""
    root = Path(__file__).resolve().parent.parent
    if (root / "package.xml").is_file() and (root / "config").is_dir():
        return root
    return None


def _ament_share() -> tuple[Path | None, str]:
    """The ament index's share dir for quadfail (or None) and why it was rejected."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError as exc:
        return None, f"ament_index_python not importable ({exc})"
    try:
        path = Path(get_package_share_directory(PACKAGE_NAME))
    except (LookupError, OSError, ValueError) as exc:
        # PackageNotFoundError is a KeyError; an unset AMENT_PREFIX_PATH is an OSError.
        return None, f"ament index: {type(exc).__name__}: {exc}"
    if not path.is_dir():
        return None, f"ament index gave {path}, which does not exist"
    return path, ""


def share_dir() -> Path:
    """Return the directory holding quadfail's package.xml and config/ (see module doc)."""
    tried: list[str] = []

    override = os.environ.get(ENV_VAR)
    if override:
        path = Path(override).expanduser()
        if path.is_dir():
            return path
        raise FileNotFoundError(f"${ENV_VAR} is set to {override!r}, which is not a directory")
    tried.append(f"${ENV_VAR} (not set)")

    source = _source_root()
    if source is not None:
        return source
    tried.append(f"source checkout above {Path(__file__).resolve().parent} (no package.xml + config/)")

    ament, why = _ament_share()
    if ament is not None:
        return ament
    tried.append(why)

    prefix_share = Path(sys.prefix) / "share" / PACKAGE_NAME
    if (prefix_share / "package.xml").is_file():
        return prefix_share
    tried.append(f"{prefix_share} (no package.xml)")

    raise FileNotFoundError("cannot find quadfail's share directory; tried: " + "; ".join(tried))


def config_dir() -> Path:
    """``<share>/config``."""
    return share_dir() / "config"


def vehicles_dir() -> Path:
    """``<share>/config/vehicles``."""
    return config_dir() / "vehicles"


def scenarios_dir() -> Path:
    """``<share>/config/scenarios``."""
    return config_dir() / "scenarios"
