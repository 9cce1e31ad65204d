"""The on-disk cache of compiled C (the model kernels, the schedule fill, the batch loops).

The on-disk cache is shared by every process of the machine (sweep workers,
parallel test runs, several users of one home directory), so a library is
published only complete and checked:

* the cache key hashes the generated source, the compiler flags, the
  compiler's path and ``--version`` and the platform (machine, system);
* one compile per key at a time: a :class:`filelock.FileLock` next to the
  library; a process that waited for it finds the library and loads it;
* the source and the library are written under unique temporary names,
  the library is loaded and its symbols are checked, and only then is it
  renamed (atomically) to its cache name;
* the size and SHA-256 of each library are recorded beside it (``.sum``) when
  it is written and compared before it is loaded: a damaged (e.g. truncated)
  library is rebuilt instead of mapped (a truncated ``.so`` kills the process
  with SIGBUS when it is loaded);
* a cached library that cannot be loaded or lacks a symbol is rebuilt.

Compiler failures raise :class:`CompileError` (an
:class:`~hldesign.errors.SolverError`, i.e. one line on the command line).  A leaf of
:mod:`hldesign.simulation`: the kernels (:mod:`~hldesign.simulation.compiled`) and the
schedule fill (:mod:`~hldesign.simulation.fill`) both compile through it.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

from hldesign._cache import registered_function
from hldesign.errors import SolverError

__all__ = ["CompileError", "cache_dir", "cache_key", "compile_cached", "have_compiler"]

log = logging.getLogger(__name__)

_FLAGS = ("-O2", "-fno-math-errno")
#: Longest wait for another process's compile of the same library [s].
LOCK_TIMEOUT_S = 600.0


class CompileError(SolverError):
    """A C compiler failed or produced a library that cannot be used."""


def cache_dir() -> Path:
    """Directory of compiled model code (``$HLDESIGN_CACHE`` or ``~/.cache/hldesign/jit``)."""
    root = os.environ.get("HLDESIGN_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "hldesign", "jit")
    return Path(root)


def have_compiler() -> str | None:
    """Path of a usable C compiler (``$CC``, gcc, cc, clang) or ``None``."""
    return _find_compiler(os.environ.get("CC"), os.environ.get("PATH"))


@functools.lru_cache(maxsize=8)
def _find_compiler(cc_env, path) -> str | None:
    for cc in (cc_env, "gcc", "cc", "clang"):
        if cc and shutil.which(cc, path=path):
            return shutil.which(cc, path=path)
    return None


@functools.lru_cache(maxsize=8)
def _compiler_version(cc: str) -> str:
    """First line of ``cc --version`` (empty if the compiler does not say)."""
    try:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return ""
    lines = (proc.stdout or proc.stderr).strip().splitlines()
    return lines[0] if lines else ""


def cache_key(source: str, cc: str, flags=_FLAGS) -> str:
    """Hash of source, flags, compiler (path and version) and platform (24 hex digits)."""
    parts = [source, " ".join(flags), cc, _compiler_version(cc), platform.machine(),
             platform.system()]
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:24]


def _record(lib: Path) -> Path:
    """The file beside ``lib`` that records its size and SHA-256 (written with the library)."""
    return lib.with_suffix(".sum")


def _digest(path: Path) -> str:
    """``"<size> <sha256>"`` of the file at ``path``."""
    h = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
            size += len(block)
    return f"{size} {h.hexdigest()}"


def _intact(lib: Path) -> str | None:
    """Why the cached ``lib`` must not be loaded (no record, size or checksum differ), or None.

    Checked *before* the library is mapped: loading a truncated shared object
    can kill the process with SIGBUS instead of raising.
    """
    try:
        expected = _record(lib).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return f"{lib.name} has no size/checksum record"
    try:
        size = lib.stat().st_size
        if expected.split(" ")[0] != str(size):
            return f"{lib.name} is {size} bytes, {expected.split(' ')[0]} were written"
        if _digest(lib) != expected:
            return f"{lib.name} does not match its checksum"
    except OSError as exc:
        return f"cannot read {lib.name}: {exc.strerror or exc}"
    return None


def _check_library(path: Path, symbols, verify: bool = False) -> str | None:
    """Why the library at ``path`` is unusable (damaged, cannot load, missing symbol), or None.

    ``verify`` first compares it with its size/checksum record (:func:`_intact`).
    """
    if verify:
        why = _intact(path)
        if why is not None:
            return why
    try:
        handle = ctypes.CDLL(str(path))
    except OSError as exc:
        return f"cannot load {path.name}: {exc}"
    missing = [s for s in symbols if not hasattr(handle, s)]
    return f"{path.name} lacks symbol(s) {', '.join(missing)}" if missing else None


def _build(cc: str, flags, source: str, folder: Path, lib: Path, symbols) -> None:
    """Compile ``source`` under temporary names, check it, rename it to ``lib``."""
    fd, src_name = tempfile.mkstemp(prefix=f".{lib.stem}.", suffix=".c", dir=folder)
    src = Path(src_name)
    tmp_lib = src.with_suffix(".so")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        cmd = [cc, *flags, "-shared", "-fPIC", str(src), "-o", str(tmp_lib), "-lm"]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise CompileError(f"cannot run the C compiler {cc}: {exc}") from exc
        if proc.returncode != 0:
            first = (proc.stderr.strip().splitlines() or ["(no message)"])[0]
            raise CompileError(f"C compilation of {lib.name} with {cc} failed: {first[:300]}")
        why = _check_library(tmp_lib, symbols)
        if why is not None:
            raise CompileError(f"the C compiler {cc} produced an unusable library: {why}")
        os.replace(src, lib.with_suffix(".c"))
        from hldesign.atomic import write_atomic

        write_atomic(_record(lib), _digest(tmp_lib) + "\n")  # the record first, then the lib
        os.replace(tmp_lib, lib)
    finally:
        src.unlink(missing_ok=True)
        tmp_lib.unlink(missing_ok=True)


def compile_cached(source: str, prefix: str, cc: str | None = None,
                   flags=_FLAGS, symbols=()) -> Path:
    """Compile C ``source`` to a shared library in the cache (once per key).

    Safe when many processes ask for the same library at once: exactly one
    compiles (under a file lock), the others wait and load its result.

    Parameters
    ----------
    source : str
        C source code.
    prefix : str
        File-name prefix in the cache.
    cc : str, optional
        C compiler (default :func:`have_compiler`).
    flags : sequence of str
        Compiler flags (part of the key).
    symbols : sequence of str
        Functions the library must export; checked before it is published
        and when a cached library is reused.

    Returns
    -------
    pathlib.Path
        The library in :func:`cache_dir`.

    Raises
    ------
    CompileError
        No compiler, the compiler failed, its library lacks a symbol, or the
        lock was not released within :data:`LOCK_TIMEOUT_S`.
    OSError
        The cache folder cannot be created or written.
    """
    from filelock import FileLock, Timeout

    cc = cc or have_compiler()
    if cc is None:
        raise CompileError("no C compiler found (set $CC or install gcc/clang)")
    key = cache_key(source, cc, flags)
    folder = cache_dir()
    lib = folder / f"{prefix}_{key}.so"
    if lib.exists() and _check_library(lib, symbols, verify=True) is None:
        return lib
    folder.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(folder / f"{prefix}_{key}.lock"), timeout=LOCK_TIMEOUT_S)
    try:
        with lock:
            if lib.exists():
                why = _check_library(lib, symbols, verify=True)
                if why is None:
                    return lib
                # an entry of an older hldesign (no record) is rebuilt quietly
                (log.info if "no size/checksum record" in why else log.warning)(
                    "rebuilding cached library: %s", why)
            log.info("compiling %s with %s", lib.name, cc)
            _build(cc, tuple(flags), source, folder, lib, symbols)
    except Timeout:
        raise CompileError(f"waited {LOCK_TIMEOUT_S:g} s for the compile lock "
                           f"{lock.lock_file}; remove it if no compiler is running") from None
    return lib


#: With ``step_from_outputs``: the step as the step-and-outputs Function, outputs dropped.


registered_function("simulation.ccache._find_compiler", _find_compiler)
registered_function("simulation.ccache._compiler_version", _compiler_version)
