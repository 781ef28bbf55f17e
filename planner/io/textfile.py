"""The input boundary: reading every file a user hands us in bounded time and memory.

Rules (README "What is guaranteed"):

- a path must not be empty or hold a NUL byte (E114); a symbolic-link loop is E113;
- only regular files are read: a FIFO, device or socket is E112 at once (a directory is E100). The path is
  ``stat``-ed first (a special file is never opened) and then opened with ``O_NONBLOCK`` and
  re-checked with ``fstat`` on the open descriptor, so a file swapped for a FIFO in between cannot
  hang the reader;
- the size is checked before reading and the read itself is bounded (``max_bytes``, per kind:
  ``MAX_BYTES``); a line longer than ``max_line_chars`` is refused (a 15 MB line is not parsed);
- the bytes must be UTF-8 without control characters other than tab, LF and CR (E102);
- a leading byte-order mark (U+FEFF) is stripped unless ``keep_bom`` (the XML parser reads it
  itself); a BOM anywhere else is an ordinary character;
- ``split_lines`` ends lines at ``\\n``, ``\\r\\n`` and ``\\r`` only.
"""
from __future__ import annotations

import errno
import os
import re
import stat

from planner.model.errors import Code, WspcError

__all__ = ["DEFAULT_MAX_BYTES", "MAX_BYTES", "MAX_LINE_CHARS", "BINARY_CHARS", "BOM", "check_path",
           "check_regular", "read_limited_bytes", "read_limited_text", "check_text", "split_lines"]

DEFAULT_MAX_BYTES = 16 * 2**20
#: Size limits per kind of file, bytes. A program of a million lines fits 16 MiB; a jobs file of
#: 100,000 jobs fits 64 MiB; a URDF of the link limit (256) with inline geometry fits 8 MiB.
MAX_BYTES = {"workspace file": DEFAULT_MAX_BYTES, "cell file": DEFAULT_MAX_BYTES, "program": DEFAULT_MAX_BYTES,
             "jobs file": 64 * 2**20, "URDF": 8 * 2**20}
#: The longest line a line-oriented file (program, jobs file) may hold, characters. A controller
#: line is far shorter; a job line holding a whole inline program stays well below it.
MAX_LINE_CHARS = 2**20
#: C0 controls other than tab, line feed and carriage return, and the two non-characters.
BINARY_CHARS = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")
BOM = "\ufeff"


def check_path(path, what: str = "file") -> str:
    """``path`` as a ``str``, refusing an empty name or one holding NUL (E114).

    Every path the user gives or a file names (cell -> XML, URDF, meshes; jobs -> cells,
    programs) passes here before the operating system sees it."""
    try:
        name = os.fsdecode(path)
    except TypeError:
        raise WspcError(Code.BAD_PATH, f"{what}: {path!r} is not a path") from None
    if name == "":
        raise WspcError(Code.BAD_PATH, f"{what}: the path is empty")
    if "\x00" in name:
        raise WspcError(Code.BAD_PATH, f"{what}: the path {name!r} holds a NUL byte", file=name.replace("\x00", "\\0"))
    return name


def _stat_error(exc: OSError, what: str, name: str) -> WspcError:
    if exc.errno == errno.ELOOP:
        return WspcError(Code.PATH_LOOP, f"{what} {name}: symbolic-link loop", file=name)
    if exc.errno == errno.ENXIO:
        return WspcError(Code.NOT_REGULAR_FILE, f"{what} {name} is not a regular file", file=name)
    return WspcError(Code.FILE_UNREADABLE, f"cannot read {what} {name}: {exc.strerror or exc}", file=name)


def _not_regular(st: os.stat_result, what: str, name: str) -> WspcError:
    if stat.S_ISDIR(st.st_mode):
        return WspcError(Code.FILE_UNREADABLE, f"cannot read {what} {name}: it is a directory", file=name)
    kinds = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
             (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))
    kind = next((word for test, word in kinds if test(st.st_mode)), "a special file")
    return WspcError(Code.NOT_REGULAR_FILE, f"{what} {name} is {kind}, not a regular file", file=name)


def check_regular(path, what: str = "file") -> os.stat_result:
    """``os.stat`` of ``path`` after checking it names an existing regular file (E114, E113,
    E112, E100), without opening it."""
    name = check_path(path, what)
    try:
        st = os.stat(name)
    except OSError as exc:
        raise _stat_error(exc, what, name) from None
    if not stat.S_ISREG(st.st_mode):
        raise _not_regular(st, what, name)
    return st


def read_limited_bytes(path, max_bytes: int = DEFAULT_MAX_BYTES, what: str = "file",
                       too_large_code: int = 101) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them (else
    ``too_large_code``). See the module docstring for the checks."""
    name = check_path(path, what)
    st = check_regular(name, what)
    if st.st_size > max_bytes:
        raise WspcError(too_large_code, f"{what} {name} is {st.st_size} bytes, more than the limit of "
                                        f"{max_bytes}", file=name)
    try:
        fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC)
    except OSError as exc:
        raise _stat_error(exc, what, name) from None
    try:
        st = os.fstat(fd)  # the file actually opened: it may have been swapped since the stat
        if not stat.S_ISREG(st.st_mode):
            raise _not_regular(st, what, name)
        chunks, total = [], 0
        while total <= max_bytes:
            chunk = os.read(fd, min(2**20, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as exc:
        raise _stat_error(exc, what, name) from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise WspcError(too_large_code, f"{what} {name} is larger than the limit of {max_bytes} "
                                        "bytes", file=name)
    return data


def read_limited_text(path, max_bytes: int = DEFAULT_MAX_BYTES, what: str = "file",
                      too_large_code: int = 101, *, keep_bom: bool = False,
                      max_line_chars: int | None = None) -> str:
    """The UTF-8 text of the regular file ``path``.

    Raises ``WspcError`` E114/E113/E112/E100 (see ``check_regular``), ``too_large_code`` (E101
    by default) for a file over ``max_bytes`` or a line over ``max_line_chars``, E102 (NUL or
    other control bytes, or not UTF-8). A leading byte-order mark is stripped unless
    ``keep_bom`` (the XML parser wants it).
    """
    name = os.fsdecode(path) if isinstance(path, (str, bytes, os.PathLike)) else str(path)
    data = read_limited_bytes(path, max_bytes, what, too_large_code)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise WspcError(Code.NOT_TEXT, f"not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start}",
                        file=name, line=line) from None
    check_text(text, name)
    if max_line_chars is not None:
        check_line_length(text, max_line_chars, name, too_large_code)
    return text if keep_bom else text.removeprefix(BOM)


def check_line_length(text: str, max_line_chars: int, name: str | None, code: int = 101) -> None:
    """``code`` (E101 by default) when a line of ``text`` is longer than ``max_line_chars``."""
    start = 0
    for m in _LINE_BREAK.finditer(text + "\n"):
        if m.start() - start > max_line_chars:
            line = text.count("\n", 0, start) + 1
            raise WspcError(code, f"line is {m.start() - start} characters long, more than the limit "
                                  f"of {max_line_chars}", file=name, line=line)
        start = m.end()


def check_text(text: str, name: str | None) -> None:
    """E102 for binary junk: a control character other than tab / newline / carriage return."""
    m = BINARY_CHARS.search(text)
    if m:
        line = text.count("\n", 0, m.start()) + 1
        raise WspcError(Code.NOT_TEXT, f"binary data: control character U+{ord(m.group()):04X} "
                             f"at offset {m.start()}", file=name, line=line)


_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def split_lines(text: str) -> list[str]:
    """The one line splitter for programs, cell files and job files: ``\\n``, ``\\r\\n`` and ``\\r``
    end a line, nothing else. (``str.splitlines`` also breaks at U+2028, U+0085, form feed…,
    which would turn a comment into code and shift every later line number.) A final line break
    does not start an empty line."""
    lines = _LINE_BREAK.split(text)
    if lines and lines[-1] == "":
        lines.pop()
    return lines
