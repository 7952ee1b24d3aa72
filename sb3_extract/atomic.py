"""Writing files and folders so that nothing half-written is ever left under the final name.

Each writer works on a temporary name beside the target and renames it into place once complete. The temporary
file or folder gets the permissions a plain ``open`` / ``mkdir`` would have given (``tempfile`` creates them
private), so that artifacts stay readable by the people they are shared with.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

__all__ = ["atomic_file", "atomic_folder", "atomic_write"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[IO[bytes]]:
    """Yield a binary handle to a temporary file that replaces ``path`` once the block ends without error."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], object]) -> Path:
    """Call ``write(handle)`` on a temporary file and rename it to ``path``; returns ``path``."""
    with atomic_file(path) as handle:
        write(handle)
    return Path(path)


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path``, on error it is removed.

    :param overwrite: replace an existing ``path`` (False: raise ``ValueError`` before anything is written)
    """
    target = Path(path)
    if target.exists() and not overwrite:
        raise ValueError(f"Output folder {target} already exists: pass --overwrite (overwrite=True) or choose another folder.")
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    try:
        yield tmp
        # everything in the folder is new: give it the modes a plain open/mkdir would have (some writers, e.g.
        # safetensors, create private files)
        for root, dirs, files in os.walk(tmp):
            for name in dirs:
                os.chmod(os.path.join(root, name), 0o777 & ~_UMASK)
            for name in files:
                os.chmod(os.path.join(root, name), 0o666 & ~_UMASK)
        os.chmod(tmp, 0o777 & ~_UMASK)
        backup = None
        if target.exists():
            backup = target.with_name(f".{target.name}.old")
            if backup.exists():
                shutil.rmtree(backup)
            target.rename(backup)
        tmp.rename(target)
        if backup is not None:
            shutil.rmtree(backup)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
