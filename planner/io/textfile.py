"""Reading text input files in bounded time and memory (XML, cell files, programs).

One reader for every file a user hands us: the size is checked with ``stat`` before anything is
read and the read itself is bounded (special files may report size 0), the bytes must be UTF-8,
and control characters (binary junk) are refused with the line they are on.
"""
from __future__ import annotations

import os
import re

from planner.model.errors import Code, WspcError

__all__ = ["DEFAULT_MAX_BYTES", "BINARY_CHARS", "read_limited_text", "check_text"]

DEFAULT_MAX_BYTES = 16 * 2**20
#: C0 controls other than tab, line feed and carriage return, and the two non-characters.
BINARY_CHARS = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")


def read_limited_text(path, max_bytes: int = DEFAULT_MAX_BYTES, what: str = "file",
                      too_large_code: int = 101) -> str:
    """The UTF-8 text of ``path``, refusing before reading anything a file over ``max_bytes``.

    Raises ``WspcError`` E100 (missing, a folder, unreadable), ``too_large_code`` (E101 by
    default; the size is checked with ``stat`` first and the read is bounded, so a huge or
    endless file is never read whole), E102 (NUL or other control bytes, or not UTF-8).
    A leading byte-order mark is kept (the XML parser wants it; other readers strip it).
    """
    name = str(path)
    try:
        size = os.stat(path).st_size
    except OSError as exc:
        raise WspcError(Code.FILE_UNREADABLE, f"cannot read {what} {name}: {exc.strerror or exc}", file=name) from None
    if size > max_bytes:
        raise WspcError(too_large_code, f"{what} {name} is {size} bytes, more than the limit of "
                                        f"{max_bytes}", file=name)
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise WspcError(Code.FILE_UNREADABLE, f"cannot read {what} {name}: {exc.strerror or exc}", file=name) from None
    if len(data) > max_bytes:
        raise WspcError(too_large_code, f"{what} {name} is larger than the limit of {max_bytes} "
                                        "bytes", file=name)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise WspcError(Code.NOT_TEXT, f"not UTF-8 text: byte 0x{data[exc.start]:02x} at offset {exc.start}",
                        file=name, line=line) from None
    check_text(text, name)
    return text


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
