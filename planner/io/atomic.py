"""The output boundary: where a command may write, and writing so that a failure never leaves a
half-written file over a good one.

Rules (README "What is guaranteed"):

- the path must not be empty or hold a NUL byte (E114);
- a symbolic link is **written through** to the file it names (the link stays a link, the target
  is replaced atomically); a link loop is E113;
- the final target, if it exists, must be a regular file: a FIFO, character or block device or
  socket is refused (E112), a directory is E100 (as it always was) — never opened, so a FIFO cannot hang the command and
  ``/dev/null`` is never replaced by a regular file;
- the target must not be one of the command's own inputs (same device and inode, so a hard link
  or a second name is caught too): E115;
- with ``suffixes`` the name must end in one of them (E116), checked before any work is written;
- a failed write (no space left, ...) is E100 with the reason and leaves the old file untouched.
"""
from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path

from planner.model.errors import Code, WspcError
from planner.io.textfile import check_path

__all__ = ["check_output_target", "file_identity", "atomic_write_text", "atomic_write_bytes", "MAX_LINK_HOPS",
           "write_error"]

#: Symbolic links followed before a chain counts as a loop (Linux's own limit is 40).
MAX_LINK_HOPS = 40


def _follow_links(name: str) -> str:
    """The path the last symbolic link of ``name`` leads to (``name`` itself when it is no link or
    does not exist yet: a dangling link is written through to where it points)."""
    for _ in range(MAX_LINK_HOPS):
        try:
            st = os.lstat(name)
        except FileNotFoundError:
            return name
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise WspcError(Code.PATH_LOOP, f"{name}: symbolic-link loop", file=name) from None
            raise WspcError(Code.FILE_UNREADABLE, f"cannot write {name}: {exc.strerror or exc}",
                            file=name) from None
        if not stat.S_ISLNK(st.st_mode):
            return name
        name = os.path.join(os.path.dirname(name), os.readlink(name))
    raise WspcError(Code.PATH_LOOP, f"{name}: symbolic-link loop (more than {MAX_LINK_HOPS} links)",
                    file=name)


def file_identity(path) -> tuple[int, int] | None:
    """(device, inode) of the file at ``path``, or None when it cannot be stat-ed: a file is the
    same file under two names (a hard link) exactly when these are equal."""
    try:
        st = os.stat(path)
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def check_output_target(path, *, inputs=(), suffixes=None, what: str = "output") -> str:
    """Check that ``path`` may be written, before anything is computed or written.

    Parameters
    ----------
    path : str or PathLike, the name the user gave (``-o``, ``--plot``, ``--out``).
    inputs : iterable of paths, the command's own input files (cell, XML, program, jobs...);
        missing ones are ignored.
    suffixes : iterable of str or None, e.g. ``(".png", ".svg", ".pdf")`` (case-insensitive);
        ``None`` accepts any name.

    Returns
    -------
    str, the path to write: ``path`` itself, or the file its symbolic link(s) lead to.

    Raises
    ------
    WspcError E114 (empty / NUL), E113 (link loop), E112 (FIFO, device, socket), E115 (one of
    the inputs), E116 (suffix), E100 (a directory; the folder does not exist).
    """
    name = check_path(path, what)
    if suffixes is not None:
        allowed = tuple(s.lower() for s in suffixes)
        suffix = Path(name).suffix.lower()
        if suffix not in allowed:
            raise WspcError(Code.BAD_OUTPUT_SUFFIX, f"{what} {name}: the suffix {suffix or '(none)'!r} "
                            f"is not one of {', '.join(allowed)}", file=name)
    target = _follow_links(name)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise WspcError(Code.PATH_LOOP, f"{name}: symbolic-link loop", file=name) from None
        raise WspcError(Code.FILE_UNREADABLE, f"cannot write {what} {name}: {exc.strerror or exc}",
                        file=name) from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise WspcError(Code.FILE_UNREADABLE, f"cannot write {what} {name}: it is a directory", file=name)
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise WspcError(Code.NOT_REGULAR_FILE, f"{what} {name} is {_kind(st.st_mode)}, not a regular "
                        "file: refused", file=name)
    if st is not None:
        for inp in inputs:
            if inp is not None and file_identity(inp) == (st.st_dev, st.st_ino):
                raise WspcError(Code.OUTPUT_IS_INPUT, f"{what} {name} is the input {os.fspath(inp)} "
                                "itself: refused (it would be overwritten)", file=name)
    folder = os.path.dirname(target) or "."
    if not os.path.isdir(folder):
        raise WspcError(Code.FILE_UNREADABLE, f"cannot write {what} {name}: the folder {folder} "
                        "does not exist", file=name)
    return target


def _kind(mode: int) -> str:
    for test, word in ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return word
    return "a special file"


def write_error(exc: OSError, name: str) -> WspcError:
    """The coded error for a failed write: E100 with the system's reason."""
    return WspcError(Code.FILE_UNREADABLE, f"cannot write {name}: {exc.strerror or exc}", file=name)


def atomic_write_text(path, text: str, encoding: str = "utf-8", *, inputs=(), suffixes=None) -> None:
    """Write ``text`` to ``path`` atomically (see ``atomic_write_bytes``)."""
    atomic_write_bytes(path, text.encode(encoding), inputs=inputs, suffixes=suffixes)


def atomic_write_bytes(path, data: bytes, *, inputs=(), suffixes=None) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder, fsync, then rename.

    The target is first checked by ``check_output_target`` (a symbolic link is written through
    to its target). The rename is atomic on POSIX: readers see the old file or the new one, never
    a torn one. A failure at any point removes the temporary file and leaves the target
    untouched. The file gets the mode the replaced file had, or the mode a plain ``open()`` would
    give a new one. Raises ``WspcError`` (see ``check_output_target``), E100 (the write failed).
    """
    target = Path(check_output_target(path, inputs=inputs, suffixes=suffixes))
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise write_error(exc, str(path)) from None
    try:
        # mkstemp makes the file 0600: give it the mode of the replaced file, or 0666 less the
        # umask for a new one.
        try:
            mode = os.stat(target).st_mode & 0o7777
        except OSError:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(tmp, mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise write_error(exc, str(path)) from None
        raise
