"""What the CLI writes, and where: stdout (the answer), stderr (one coded line per error, and
"wrote ..." lines), files (atomic, checked before anything is computed).

- A stdout that fails (``| head -1``, ``| true``, ``> /dev/full``, closed) raises
  ``StdoutLost``; ``main`` ends quietly with exit code 141 (the shell's SIGPIPE code).
- ``native_output_silenced``: what C/C++ libraries (OMPL, urdfdom) print to the process's
  file descriptors 1 and 2 during a command is dropped (kept with ``WSPC_DEBUG=1``), and Python
  warnings (numpy RuntimeWarnings) are not shown: the user sees our lines only.
"""
from __future__ import annotations

import contextlib
import errno
import os
import sys
import warnings

from planner.io.atomic import atomic_write_bytes, check_output_target

__all__ = [
    "StdoutLost",
    "info",
    "native_output_silenced",
    "prepare_target",
    "put",
    "write",
    "write_bytes",
]

_LOST = {errno.EPIPE, errno.ENOSPC, errno.EBADF, errno.EIO}


class StdoutLost(Exception):
    """stdout cannot take the answer (closed pipe, full disk, closed descriptor)."""


@contextlib.contextmanager
def _stdout_guard():
    """stdout, with its failures (closed, broken pipe, full disk) turned into ``StdoutLost``."""
    if sys.stdout is None:
        raise StdoutLost()
    try:
        yield sys.stdout
    except (BrokenPipeError, ValueError):
        raise StdoutLost() from None
    except OSError as exc:
        if exc.errno in _LOST:
            raise StdoutLost() from None
        raise


def write(text: str) -> None:
    """Text to stdout; ``StdoutLost`` when stdout fails."""
    with _stdout_guard() as out:
        out.write(text)
        out.flush()


def write_bytes(data: bytes) -> None:
    """Bytes to stdout (a PNG); ``StdoutLost`` when stdout fails."""
    with _stdout_guard() as out:
        out.flush()
        out.buffer.write(data)
        out.buffer.flush()


def info(args, text: str) -> None:
    """A line for the user on stderr, unless ``--quiet``."""
    if getattr(args, "quiet", False) or sys.stderr is None:
        return
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass  # a lost stderr must not turn a good answer into a failure


def prepare_target(path: str | None, *, inputs=(), suffixes=None):
    """None (no output asked), "-" (stdout) or the checked path to write (E803 refused)."""
    if path is None or path == "-":
        return path
    return check_output_target(path, inputs=[i for i in inputs if i], suffixes=suffixes)


def put(args, target, data: str | bytes, what: str) -> None:
    """Write ``data`` to a target from ``prepare_target``: stdout for "-", else atomically,
    with one line on stderr saying what was written."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    if target == "-":
        if isinstance(data, str):
            write(data)
        else:
            write_bytes(raw)
        return
    atomic_write_bytes(target, raw)
    info(args, f"wrote {what} to {target} ({len(raw)} bytes)")


@contextlib.contextmanager
def native_output_silenced():
    """Drop what native libraries print on fds 1/2 while the block runs (see module doc).
    Python's own ``sys.stdout``/``sys.stderr`` keep writing where they wrote before."""
    if os.environ.get("WSPC_DEBUG"):
        yield
        return
    swapped = []
    try:
        for fd, name in ((1, "stdout"), (2, "stderr")):
            stream = getattr(sys, name)
            if stream is None or stream is not getattr(sys, f"__{name}__"):
                continue  # replaced (tests' capture) or closed: leave it alone
            try:
                stream.flush()
                if stream.fileno() != fd:
                    continue
                keep = os.dup(fd)
            except (OSError, ValueError, AttributeError):
                continue
            mine = os.fdopen(keep, "w", encoding=stream.encoding, errors=stream.errors,
                             closefd=False)
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, fd)
            os.close(null)
            setattr(sys, name, mine)
            swapped.append((fd, name, stream, keep, mine))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        for fd, name, stream, keep, mine in reversed(swapped):
            try:
                mine.flush()
            except (OSError, ValueError):
                pass
            os.dup2(keep, fd)
            os.close(keep)
            setattr(sys, name, stream)
