"""Compiled kernels and numba's on-disk cache: `njit` is numba's, with a cache that cannot go stale.

numba's cache (`cache=True`) checks only the source file of the function it caches. A kernel that
calls a kernel of another module carries the callee's machine code inside its own; when the callee's
file changes, the caller's cache entry still matches the caller's (unchanged) file and numba loads
the old code. Module-level constants a kernel reads are frozen into it the same way. So `njit` here
keys the cache directory on a digest of the kernel sources: every quadfail module that mentions
numba or njit, and every quadfail module those import, transitively (numba reads
`numba.config.CACHE_DIR` when a function is decorated, and only then). Any change to any of them
gives a new directory and so a fresh compile; within one digest numba's own checks (the function's
file, its bytecode, the signature, the CPU, numba's version) still apply.

Where the cache lives: under `$NUMBA_CACHE_DIR` if set, else beside the sources (the `__pycache__`
of this package, where old digests are removed when a new one is made), else the user's cache
folder (`$XDG_CACHE_HOME` or ~/.cache). Where none is writable the kernels compile on every start.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numba.core.config

ROOT = Path(__file__).resolve().parent.parent  # the folder that holds the quadfail packages
config: Any = numba.core.config  # (its settings are set at run time: no types)
DIGEST_CHARS = 16


def njit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """`numba.njit(**options)`; with cache=True the cache directory is keyed on `source_digest()`."""

    def decorate(function: Callable[..., Any]) -> Any:
        if not options.get("cache"):
            return numba.njit(**options)(function)
        directory = cache_dir()
        if directory is None:  # nowhere to keep a cache we can trust: compile on every start
            return numba.njit(**dict(options, cache=False))(function)
        saved = config.CACHE_DIR
        config.CACHE_DIR = str(directory)
        try:
            return numba.njit(**options)(function)
        finally:
            config.CACHE_DIR = saved

    return decorate


def set_threads(n: int) -> None:
    """Run the parallel kernels on n threads in this process (a Ray task with one CPU: 1)."""
    numba.set_num_threads(n)


def _module_file(module: str) -> Path | None:
    base = ROOT.joinpath(*module.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


_IMPORT = re.compile(r"^[ \t]*(?:from[ \t]+(\.*[\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#]*)"  # from X import a, b
                     r"|import[ \t]+([^\n#]*))", re.M)  # import X, Y


def _imported_files(path: Path) -> set[Path]:
    """The quadfail source files `path` imports, at module level or inside functions (a regular
    expression rather than `ast`: ten times faster, and a line it takes for an import only adds a file)."""
    package = path.relative_to(ROOT).with_suffix("").parts[:-1]
    found = set()
    for match in _IMPORT.finditer(path.read_text(errors="replace")):
        base, names, plain = match.groups()
        if plain is not None:
            modules = [name.split()[0] for name in plain.split(",") if name.split()]
        else:
            dots = len(base) - len(base.lstrip("."))
            if dots:  # relative: from the package `dots - 1` levels above this file's
                base = ".".join([*package[:len(package) - (dots - 1)], base[dots:]]).strip(".")
            modules = [base] + [f"{base}.{name.split()[0]}" for name in names.strip("()").split(",") if name.split()]
        for module in modules:
            if module.startswith("quadfail_") and (file := _module_file(module)) is not None:
                found.add(file)
    return found


def kernel_sources() -> list[Path]:
    """Every quadfail source file a compiled kernel can depend on (see the module docstring)."""
    pending = [path for path in sorted(ROOT.glob("quadfail_*/**/*.py"))
               if "numba" in (text := path.read_text(errors="replace")) or "njit" in text]
    seen: set[Path] = set()
    while pending:
        path = pending.pop()
        if path not in seen:
            seen.add(path)
            pending.extend(_imported_files(path) - seen)
    return sorted(seen)


@functools.lru_cache(maxsize=1)
def source_digest() -> str:
    """SHA-256 over the paths and bytes of `kernel_sources()`."""
    digest = hashlib.sha256()
    for path in kernel_sources():
        digest.update(path.relative_to(ROOT).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


def _writable(directory: Path) -> bool:
    try:
        directory.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=directory).close()
    except OSError:
        return False
    return True


@functools.lru_cache(maxsize=1)
def cache_dir() -> Path | None:
    """This process's numba cache directory for quadfail kernels, or None where none can be used."""
    try:
        name = source_digest()[:DIGEST_CHARS]
    except (OSError, ValueError):  # sources we cannot read: no cache rather than a stale one
        return None
    in_tree = Path(__file__).resolve().parent / "__pycache__" / "kernels"
    roots = [in_tree, Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "quadfail" / "kernels"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        roots.insert(0, Path(os.environ["NUMBA_CACHE_DIR"]) / "quadfail")
    for root in roots:
        directory = root / name
        fresh = not directory.exists()
        if not _writable(directory):
            continue
        if fresh and root == in_tree:  # only this checkout uses it: drop the caches of its older sources
            for old in root.iterdir():
                if old.name != name and old.is_dir():
                    shutil.rmtree(old, ignore_errors=True)
        return directory
    return None
