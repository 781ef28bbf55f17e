"""Writing files so that a failure never leaves a half-written file over a good one."""
from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from planner.model.errors import Code, WspcError

__all__ = ["atomic_write_text", "atomic_write_bytes", "check_output_target"]


def check_output_target(path, *, inputs=(), suffixes=None) -> Path:
    """Check an output path before anything is computed or written; return the path to write.

    Refused (E803): an empty path or one with a NUL byte; a suffix not in ``suffixes`` (e.g.
    ``(".png",)``, compared case-insensitively); an existing directory, FIFO, device or socket;
    the command's own input files (``inputs``, compared as the files they name). A symlink is
    followed: the file it points to is replaced, the link stays.
    """
    text = os.fspath(path)
    if not text or "\0" in text:
        raise WspcError(Code.BAD_OUTPUT_TARGET, f"output path {text!r} is empty or has a NUL byte")
    p = Path(text)
    if suffixes is not None and p.suffix.lower() not in {s.lower() for s in suffixes}:
        raise WspcError(Code.BAD_OUTPUT_TARGET, f"{text}: expected a {' or '.join(suffixes)} file name, "
                        f"got suffix {p.suffix or '(none)'!r}", file=text)
    if p.is_symlink():
        p = Path(os.path.realpath(p))
    try:
        st = os.stat(p)
    except OSError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise WspcError(Code.BAD_OUTPUT_TARGET, f"{text} is not a regular file (a directory, FIFO, "
                        "device or socket): not overwritten", file=text)
    for inp in inputs:
        if inp is None or str(inp) in ("", "-"):
            continue
        try:
            same = st is not None and os.path.samefile(p, inp)
        except OSError:
            same = False
        if same or os.path.realpath(p) == os.path.realpath(inp):
            raise WspcError(Code.BAD_OUTPUT_TARGET, f"{text} is an input of this command: not overwritten",
                            file=text)
    return p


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
