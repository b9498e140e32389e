"""The software version stamped into every artefact (bags, DP tables, policies, reports)."""

import subprocess
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path


def software_version() -> str:
    """The package version, plus the git commit when run from a checkout."""
    try:
        base = version("quadfail")
    except PackageNotFoundError:
        base = "0+unknown"
    root = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return f"{base}+g{commit}{'.dirty' if dirty else ''}"
    except (OSError, subprocess.SubprocessError):
        return base
