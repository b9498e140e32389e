"""Compiled kernels and numba's cache (`quadfail_core.compiled`): a kernel that calls a kernel of another
module sees that module's changes in the next process, though numba's own cache would serve it stale.

Each check runs in fresh subprocesses on a copy of quadfail_core and a two-module probe package
beside it, so the repository's own caches are never touched.
"""

from __future__ import annotations

import importlib
import inspect
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from quadfail_core import compiled

REPO = Path(__file__).resolve().parent.parent

CALLEE = """
from quadfail_core.compiled import njit


@njit(cache=True)
def value():
    return {value}
"""
KEYED_CALLER = """
from quadfail_core.compiled import njit
from quadfail_probe.callee import value


@njit(cache=True)
def twice():
    return 2.0 * value()
"""
PLAIN_CALLER = """
from numba import njit
from quadfail_probe.callee import value


@njit(cache=True)
def twice():
    return 2.0 * value()
"""
PROBE = """
import quadfail_probe.keyed, quadfail_probe.plain
print(quadfail_probe.keyed.twice(), quadfail_probe.plain.twice())
"""


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    shutil.copytree(REPO / "quadfail_core", tmp_path / "quadfail_core", ignore=shutil.ignore_patterns("__pycache__"))
    probe = tmp_path / "quadfail_probe"
    probe.mkdir()
    (probe / "__init__.py").write_text("")
    (probe / "callee.py").write_text(CALLEE.format(value="1.0"))
    (probe / "keyed.py").write_text(KEYED_CALLER)
    (probe / "plain.py").write_text(PLAIN_CALLER)
    return tmp_path


def run(tree: Path, debug: bool = False) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["PYTHONPATH"] = str(tree)
    if debug:
        env["NUMBA_DEBUG_CACHE"] = "1"
    done = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_a_changed_callee_in_another_module_is_recompiled_into_its_callers(tree):
    assert run(tree).split() == ["2.0", "2.0"]
    assert "data loaded" in run(tree, debug=True)  # the second process loads the cache: caching still works
    (tree / "quadfail_probe" / "callee.py").write_text(CALLEE.format(value="3.0"))
    keyed, plain = run(tree).split()
    assert keyed == "6.0"  # the callee's change reached its caller in the other module
    assert plain == "2.0"  # the control: numba's cache alone serves the caller's stale copy of the callee
    assert len(list((tree / "quadfail_core" / "__pycache__" / "kernels").iterdir())) == 1  # the old digest is gone


def test_the_digest_covers_the_kernel_modules_and_what_they_import():
    sources = {path.relative_to(REPO).as_posix() for path in compiled.kernel_sources()}
    for name in ("quadfail_core/kinematics.py", "quadfail_core/compiled.py", "quadfail_controller/baseline.py",
                 "quadfail_controller/dp/kernels.py", "quadfail_controller/ddpg/kernels.py",
                 "quadfail_controller/relaxed_hover/policy.py", "quadfail_controller/fault_tolerant.py",
                 "quadfail_controller/position_hold.py",  # constants the DDPG kernel reads
                 "quadfail_sim/dynamics.py", "quadfail_core/state.py"):
        assert name in sources, name
    assert not any(name.startswith(("quadfail_cli/", "quadfail_eval/", "quadfail_bag/")) for name in sources)


KERNEL_MODULES = ("quadfail_core.kinematics", "quadfail_controller.baseline", "quadfail_controller.fault_tolerant",
                  "quadfail_controller.dp.kernels", "quadfail_controller.ddpg.kernels",
                  "quadfail_controller.relaxed_hover.policy", "quadfail_sim.dynamics", "quadfail_fault.detector")


def _kernels(module) -> dict:
    from numba.core.registry import CPUDispatcher

    return {name: f for name, f in vars(module).items()
            if isinstance(f, CPUDispatcher) and f.__module__ == module.__name__}


def _calls_another_module(kernel, module_name: str) -> bool:
    """Whether the kernel reads a compiled function of another module (by name or as module.name)."""
    from numba.core.registry import CPUDispatcher

    names = set(kernel.py_func.__code__.co_names)
    for used in names & set(kernel.py_func.__globals__):
        target = kernel.py_func.__globals__[used]
        targets = [getattr(target, n, None) for n in names] if inspect.ismodule(target) else [target]
        if any(isinstance(t, CPUDispatcher) and t.__module__ != module_name for t in targets):
            return True
    return False


@pytest.mark.parametrize("name", KERNEL_MODULES)
def test_every_kernel_that_calls_another_modules_kernel_has_a_keyed_cache(name):
    """The rule the cache relies on: a module whose kernels call kernels of another module compiles
    them all through quadfail_core.compiled (whose cache directory is keyed on the sources); a module
    of self-contained kernels may keep numba's own cache."""
    module = importlib.import_module(name)
    kernels = _kernels(module)
    assert kernels, name
    if any(_calls_another_module(kernel, name) for kernel in kernels.values()):
        for kernel_name, kernel in kernels.items():
            assert Path(kernel._cache.cache_path).is_relative_to(compiled.cache_dir()), (name, kernel_name)
