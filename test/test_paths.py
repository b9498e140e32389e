"""quadfail_core.paths: the share-directory lookup order (see its docstring)."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parent.parent
PATHS_PY = REPO / "quadfail_core" / "paths.py"


def _load_copy(dest_pkg: Path) -> ModuleType:
    """Load a copy of paths.py placed at dest_pkg/paths.py (i.e. not in a source checkout)."""
    dest_pkg.mkdir(parents=True)
    shutil.copy(PATHS_PY, dest_pkg / "paths.py")
    spec = importlib.util.spec_from_file_location("_paths_copy", dest_pkg / "paths.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _fake_prefix(prefix: Path) -> Path:
    (prefix / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (prefix / "share/ament_index/resource_index/packages/quadfail").touch()
    share = prefix / "share/quadfail"
    (share / "config").mkdir(parents=True)
    (share / "package.xml").write_text("<package/>")
    return share


def test_import_pulls_in_no_ros():
    code = (
        "import importlib.util, sys\n"
        f"spec = importlib.util.spec_from_file_location('p', {str(PATHS_PY)!r})\n"
        "spec.loader.exec_module(importlib.util.module_from_spec(spec))\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'ament_index_python')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_env_override_wins(tmp_path, monkeypatch):
    from quadfail_core import paths

    monkeypatch.setenv("QUADFAIL_SHARE", str(tmp_path))
    assert paths.share_dir() == tmp_path
    assert paths.scenarios_dir() == tmp_path / "config" / "scenarios"
    monkeypatch.setenv("QUADFAIL_SHARE", str(tmp_path / "nope"))
    with pytest.raises(FileNotFoundError, match="QUADFAIL_SHARE"):
        paths.share_dir()


def test_source_checkout_beats_ament_index(tmp_path, monkeypatch):
    if not (REPO / "config").is_dir():
        pytest.skip("this checkout has no config/ yet")
    from quadfail_core import paths

    _fake_prefix(tmp_path / "prefix")
    monkeypatch.delenv("QUADFAIL_SHARE", raising=False)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    if Path(paths.__file__).resolve().parent.parent != REPO:
        pytest.skip("quadfail_core is not imported from this checkout")
    assert paths.share_dir() == REPO
    assert paths.vehicles_dir() == REPO / "config" / "vehicles"


def test_installed_copy_uses_ament_index(tmp_path, monkeypatch):
    pytest.importorskip("ament_index_python")
    mod = _load_copy(tmp_path / "site-packages" / "quadfail_core")
    share = _fake_prefix(tmp_path / "prefix")
    monkeypatch.delenv("QUADFAIL_SHARE", raising=False)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    assert mod.share_dir() == share


def test_installed_copy_falls_back_to_sys_prefix_then_fails(tmp_path, monkeypatch):
    mod = _load_copy(tmp_path / "site-packages" / "quadfail_core")
    monkeypatch.delenv("QUADFAIL_SHARE", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.setattr(sys, "prefix", str(tmp_path / "venv"))
    with pytest.raises(FileNotFoundError) as err:
        mod.share_dir()
    for tried in ("QUADFAIL_SHARE", "source checkout", "ament", str(tmp_path / "venv" / "share" / "quadfail")):
        assert tried in str(err.value)
    share = _fake_prefix(tmp_path / "venv")
    assert mod.share_dir() == share
