"""Nothing lost: a write either leaves the new file whole or the old file untouched (issue 8).

Both writers are exercised: ``write_xml`` (workspace sets) and ``atomic_write_text`` (programs,
JSON). Failures are injected at every step of temp file + write + fsync + rename; afterwards the
old file is intact byte for byte and no temporary file is left in the folder.
"""
from __future__ import annotations

import errno
import os
import stat
import threading
from pathlib import Path

import pytest

from planner.io import atomic
from planner.io.atomic import atomic_write_text
from planner.io.workspace_xml import to_xml_string, write_xml
from planner.rules.validation import parse_xml
from planner.model.errors import WspcError
from planner.model.workspace import Workspace, WorkspaceSet

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
OLD = b"old good content \xe2\x9c\x93\r\nline 2\n"
WSET = parse_xml(CONFIGS / "spec_example.xml")
PROGRAM = "Program\n  Attach ROBOT\n" + "  Moves ROBOT #{500, 0, 0, 0, 0, 0}\n" * 200 + \
          "  Detach ROBOT\nEnd Program\n"


def _write_program(path):
    atomic_write_text(path, PROGRAM)


def _write_set(path):
    write_xml(WSET, path)


WRITERS = {"program": (_write_program, PROGRAM.encode()),
           "xml": (_write_set, to_xml_string(WSET).encode())}


@pytest.fixture
def target(tmp_path):
    p = tmp_path / "out.file"
    p.write_bytes(OLD)
    return p


def _assert_untouched(p: Path):
    assert p.read_bytes() == OLD
    assert sorted(os.listdir(p.parent)) == [p.name], "a temporary file was left behind"


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_successful_write_replaces_the_file_whole(writer, target):
    fn, expected = WRITERS[writer]
    fn(target)
    assert target.read_bytes() == expected
    assert os.listdir(target.parent) == [target.name]


def test_text_is_written_verbatim_crlf_and_unicode(tmp_path):
    p = tmp_path / "p.prg"
    text = "' Zelle Ü 工位 🤖\r\nMoves ROBOT #{1,2,3,0,0,0}\n\tlast"
    atomic_write_text(p, text)
    assert p.read_bytes() == text.encode("utf-8")


def _raise(exc):
    def f(*a, **kw):
        raise exc
    return f


FAILURES = {
    "replace_oserror": ("replace", OSError(errno.EXDEV, "Invalid cross-device link")),
    "fsync_oserror": ("fsync", OSError(errno.EIO, "Input/output error")),
    "mkstemp_oserror": ("mkstemp", OSError(errno.EMFILE, "Too many open files")),
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
@pytest.mark.parametrize("failure", sorted(FAILURES))
def test_os_failure_keeps_the_old_file_and_no_temp(writer, failure, target, monkeypatch):
    where, exc = FAILURES[failure]
    if where == "mkstemp":
        monkeypatch.setattr(atomic.tempfile, "mkstemp", _raise(exc))
    else:
        monkeypatch.setattr(atomic.os, where, _raise(exc))
    with pytest.raises(WspcError) as ei:
        WRITERS[writer][0](target)
    assert ei.value.code == 100 and str(target) in str(ei.value)
    monkeypatch.undo()
    _assert_untouched(target)


def _half_writer(exc):
    """An ``os.fdopen`` whose file writes half of the text, then raises ``exc``."""
    real = os.fdopen

    def fdopen(fd, *a, **kw):
        fh = real(fd, *a, **kw)

        class Half:
            def __enter__(self):
                return self

            def __exit__(self, *e):
                fh.close()
                return False

            def write(self, s):
                fh.write(s[:len(s) // 2])
                fh.flush()
                raise exc

            def flush(self):
                fh.flush()

            def fileno(self):
                return fh.fileno()

        return Half()
    return fdopen


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_disk_full_after_half_the_text(writer, target, monkeypatch):
    monkeypatch.setattr(atomic.os, "fdopen",
                        _half_writer(OSError(errno.ENOSPC, "No space left on device")))
    with pytest.raises(WspcError) as ei:
        WRITERS[writer][0](target)
    assert ei.value.code == 100 and "No space left" in ei.value.message
    monkeypatch.undo()
    _assert_untouched(target)


@pytest.mark.parametrize("writer", sorted(WRITERS))
@pytest.mark.parametrize("exc", [KeyboardInterrupt(), RuntimeError("bug")])
def test_interrupt_mid_write_propagates_and_cleans_up(writer, exc, target, monkeypatch):
    # Not an OSError: it is not turned into E100, but the temp file still goes.
    monkeypatch.setattr(atomic.os, "fdopen", _half_writer(exc))
    with pytest.raises(type(exc)):
        WRITERS[writer][0](target)
    monkeypatch.undo()
    _assert_untouched(target)


def test_interrupt_at_the_rename(target, monkeypatch):
    monkeypatch.setattr(atomic.os, "replace", _raise(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        _write_program(target)
    monkeypatch.undo()
    _assert_untouched(target)


def test_unwritable_content_fails_before_touching_the_file(target):
    bad = WorkspaceSet((Workspace(1, (0,) * 6, (1, 1, 1), 1, name="bell \x07"),))
    with pytest.raises(WspcError) as ei:
        write_xml(bad, target)
    assert ei.value.code == 102
    _assert_untouched(target)


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_missing_folder_is_e100(writer, tmp_path):
    p = tmp_path / "no" / "such" / "folder" / "out.file"
    with pytest.raises(WspcError) as ei:
        WRITERS[writer][0](p)
    assert ei.value.code == 100 and ei.value.file == str(p)
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_target_is_a_folder_is_e100(writer, tmp_path):
    p = tmp_path / "adir"
    p.mkdir()
    (p / "keep").write_bytes(OLD)
    with pytest.raises(WspcError) as ei:
        WRITERS[writer][0](p)
    assert ei.value.code == 100
    assert sorted(os.listdir(tmp_path)) == ["adir"] and (p / "keep").read_bytes() == OLD


def _permissions_apply(folder: Path) -> bool:
    try:
        (folder / ".probe").write_bytes(b"")
    except PermissionError:
        return True
    (folder / ".probe").unlink()
    return False


@pytest.mark.parametrize("writer", sorted(WRITERS))
def test_read_only_folder_is_e100(writer, target):
    folder = target.parent
    mode = folder.stat().st_mode
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        if not _permissions_apply(folder):
            pytest.skip("running as root: folder permissions do not apply")
        with pytest.raises(WspcError) as ei:
            WRITERS[writer][0](target)
        assert ei.value.code == 100 and "ermission" in ei.value.message
    finally:
        folder.chmod(mode)
    _assert_untouched(target)


def test_readers_never_see_a_torn_file(tmp_path):
    # Rename is atomic: a concurrent reader sees the old text or the new one, never a mix.
    p = tmp_path / "prog.prg"
    a, b = "A" * 200_000, "B" * 300_000
    atomic_write_text(p, a)
    seen, stop = set(), threading.Event()

    def read():
        while not stop.is_set():
            seen.add(p.read_text())

    t = threading.Thread(target=read)
    t.start()
    try:
        for k in range(60):
            atomic_write_text(p, b if k % 2 == 0 else a)
    finally:
        stop.set()
        t.join()
    assert seen <= {a, b} and seen
    assert os.listdir(tmp_path) == ["prog.prg"]


def test_regression_replaced_file_keeps_its_permissions(target):
    target.chmod(0o644)
    _write_program(target)
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
