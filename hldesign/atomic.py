"""Atomic file writes: a file at its target is either absent or complete.

Every file hldesign writes (``simulate --out``, rig logs, JSON results,
reports, figures, tuned parameter sets) goes through :func:`atomic_file`:

1. a temporary file is created *in the target's directory* (so the final
   rename stays on one file system): ``.<name>.<random>.tmp``;
2. the content is written, flushed and ``fsync``-ed;
3. the temporary file is renamed over the target with :func:`os.replace`
   (atomic on POSIX and Windows), and the directory is synced.

If anything fails on the way (full disk, quota, a vanished directory, an
interrupt), the temporary file is removed: nothing is left at the target (an
existing file there is untouched) and an :class:`OSError` becomes one
:class:`~hldesign.errors.OutputWriteError` naming the file and the reason.

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> write_atomic(d / "a.txt", "hello\\n").read_text()
'hello\\n'
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from pathlib import Path

from hldesign.errors import OutputExistsError, OutputWriteError

__all__ = ["atomic_file", "write_atomic", "save_figure_atomic", "write_error"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_error(path, exc: OSError) -> OutputWriteError:
    """The one-line error of a failed write of ``path``.

    Parameters
    ----------
    path : path
        The target file.
    exc : OSError
        What the operating system said.

    Returns
    -------
    OutputWriteError
    """
    why = exc.strerror or str(exc) or type(exc).__name__
    hint = " (the disk is full)" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else ""
    return OutputWriteError(f"cannot write {path}: {why}{hint}; nothing was written there",
                            path=Path(path))


def _open(fd: int, mode: str, encoding, newline):
    """``os.fdopen`` (a hook for the full-disk tests)."""
    if "b" in mode:
        return os.fdopen(fd, mode)
    return os.fdopen(fd, mode, encoding=encoding or "utf-8", newline=newline)


def _sync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError, AttributeError):
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_file(path, mode: str = "wb", *, overwrite: bool = True, encoding: str | None = None,
                newline: str | None = None):
    """Open a temporary file that replaces ``path`` when the block ends normally.

    Parameters
    ----------
    path : str or os.PathLike
        The target file.
    mode : {"wb", "w"}
        Binary or text.
    overwrite : bool
        Replace an existing ``path`` (default); ``False`` refuses it before
        anything is written.
    encoding, newline : str, optional
        For text mode (default UTF-8).

    Yields
    ------
    file object
        Write the content to it (do not close it).

    Raises
    ------
    OutputExistsError
        ``path`` exists and ``overwrite`` is false, or it is a directory.
    OutputWriteError
        The write failed (the message is one line; nothing is left at ``path``).
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"mode {mode!r}: use 'wb' or 'w'")
    path = Path(path)
    if path.is_dir():
        raise OutputExistsError(f"{path} is a directory, not a file")
    if path.exists() and not overwrite:
        raise OutputExistsError(f"{path} exists; refusing to overwrite it (use --force)")
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise write_error(path, exc) from None
    tmp = Path(tmp_name)
    done = False
    try:
        try:
            fh = _open(fd, mode, encoding, newline)
        except BaseException:
            os.close(fd)
            raise
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        with contextlib.suppress(OSError):
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
        done = True
        _sync_dir(folder)
    except OSError as exc:
        raise write_error(path, exc) from None
    finally:
        if not done:
            with contextlib.suppress(OSError):
                tmp.unlink()


def write_atomic(path, data, *, overwrite: bool = True, encoding: str = "utf-8") -> Path:
    """Write ``data`` (``str`` or ``bytes``) to ``path`` atomically (see :func:`atomic_file`).

    Parameters
    ----------
    path : str or os.PathLike
        The target file.
    data : str or bytes
        The content.
    overwrite : bool
        Replace an existing file (default).
    encoding : str
        Encoding of text ``data``.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    binary = isinstance(data, (bytes, bytearray, memoryview))
    with atomic_file(path, "wb" if binary else "w", overwrite=overwrite,
                     encoding=encoding) as fh:
        fh.write(data)
    return Path(path)


def save_figure_atomic(fig, path, *, overwrite: bool = True, **kwargs) -> Path:
    """``fig.savefig(path, **kwargs)`` through :func:`atomic_file` (format from the suffix).

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or os.PathLike
        The target file (``.png``, ``.pdf``, ``.svg``, ...).
    overwrite : bool
        Replace an existing file (default).
    **kwargs
        Passed to :meth:`~matplotlib.figure.Figure.savefig`.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    path = Path(path)
    kwargs.setdefault("format", path.suffix.lstrip(".").lower() or "png")
    with atomic_file(path, "wb", overwrite=overwrite) as fh:
        fig.savefig(fh, **kwargs)
    return path
