"""Atomic file output: a reader, or a kill at any moment, sees a complete file or none.

Every writer here writes to a temporary file *in the target's folder* (so that the final rename
never crosses a file system), flushes and fsyncs it, then ``os.replace``-s it onto the target
and fsyncs the folder. On any exception, including ``KeyboardInterrupt``, the temporary file is
removed and the target is left as it was (absent, or the previous complete version).
:func:`safeguard_nn.saturation.checkpoint.save_checkpoint` writes torch files through
:func:`atomic_open`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_open", "atomic_replace_dir", "atomic_write_bytes", "atomic_write_text"]

TMP_SUFFIX = ".tmp"


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Open a binary file that appears at ``path`` only when the ``with`` block succeeds.

    Example:
        >>> with atomic_open(run_dir / "figure.png") as f:   # doctest: +SKIP
        ...     fig.savefig(f, format="png")
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=TMP_SUFFIX, dir=target.parent)
    try:
        os.chmod(tmp, 0o644)
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    _fsync_dir(target.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, rename)."""
    with atomic_open(path) as f:
        f.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (temporary file, fsync, rename)."""
    atomic_write_bytes(path, text.encode(encoding))


def atomic_replace_dir(staging: str | os.PathLike[str], target: str | os.PathLike[str]) -> None:
    """Move a fully written folder ``staging`` to ``target`` (same parent folder).

    An existing ``target`` is first renamed aside and removed after the move, so ``target``
    always names either the old complete folder or the new one (never a half-written one).
    """
    staging, target = Path(staging), Path(target)
    old: Path | None = None
    if target.exists():
        old = target.with_name(f".{target.name}.old{TMP_SUFFIX}")
        if old.exists():
            shutil.rmtree(old)
        os.replace(target, old)
    os.replace(staging, target)
    _fsync_dir(target.parent)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
