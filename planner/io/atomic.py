"""Writing files so that a failure never leaves a half-written file over a good one."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from planner.model.errors import Code, WspcError

__all__ = ["atomic_write_text", "atomic_write_bytes"]


def atomic_write_text(path, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (see ``atomic_write_bytes``)."""
    atomic_write_bytes(path, text.encode(encoding))


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder, fsync, then rename.

    The rename is atomic on POSIX: readers see the old file or the new one, never a torn one.
    A failure at any point removes the temporary file and leaves ``path`` untouched. The file
    gets the mode the replaced file had, or the mode a plain ``open()`` would give a new one.
    Raises ``WspcError`` 100 when the folder cannot be written.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise WspcError(Code.FILE_UNREADABLE, f"cannot write {path}: {exc.strerror or exc}", file=str(path)) from None
    try:
        # mkstemp makes the file 0600: give it the mode of the replaced file, or 0666 less the
        # umask for a new one.
        try:
            mode = os.stat(path).st_mode & 0o7777
        except OSError:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise WspcError(Code.FILE_UNREADABLE, f"cannot write {path}: {exc.strerror or exc}", file=str(path)) from None
        raise
