"""The input and output boundaries (issue 16): regular files only, paths without NUL, link
loops coded, symlinks written through, a command's own inputs never overwritten, suffixes
checked before anything is written. Each test is named for the defect it pins; each was seen to
fail (hang, traceback, or a replaced special file) before the boundary existed."""
from __future__ import annotations

import os
import threading

import pytest

from planner.io.atomic import atomic_write_text, check_output_target
from planner.io.textfile import read_limited_text
from planner.model.errors import WspcError


def _code(fn, *a, **kw) -> int:
    with pytest.raises(WspcError) as ei:
        fn(*a, **kw)
    return ei.value.code


def _no_hang(fn, *a, **kw):
    """Run ``fn`` in a thread; fail (instead of hanging the suite) when it blocks."""
    out = {}

    def run():
        try:
            out["value"] = fn(*a, **kw)
        except BaseException as exc:  # noqa: BLE001 - handed back to the test
            out["exc"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(20)
    assert not t.is_alive(), f"{fn.__name__} blocked"
    if "exc" in out:
        raise out["exc"]
    return out.get("value")


# ---- input side ------------------------------------------------------------------------------

def test_fifo_input_is_refused_at_once(tmp_path):
    fifo = tmp_path / "set.xml"
    os.mkfifo(fifo)
    assert _code(_no_hang, read_limited_text, fifo, what="workspace file") == 112


def test_device_input_is_refused_without_reading():
    assert _code(read_limited_text, "/dev/zero") == 112
    assert _code(read_limited_text, "/dev/null") == 112


def test_directory_input_is_e100(tmp_path):
    assert _code(read_limited_text, tmp_path) == 100


def test_symlink_loop_input_is_e113(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.symlink_to(b)
    b.symlink_to(a)
    assert _code(read_limited_text, a) == 113


@pytest.mark.parametrize("path", ["", "a\x00b.xml"])
def test_nul_or_empty_input_path_is_e114(path):
    assert _code(read_limited_text, path) == 114


def test_file_swapped_for_fifo_after_stat_does_not_hang(tmp_path, monkeypatch):
    """The fstat re-check: the stat says regular file, the open finds a FIFO."""
    from planner.io import textfile
    p = tmp_path / "x.prg"
    p.write_text("Program\nEnd Program\n")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    real_open = os.open
    monkeypatch.setattr(textfile.os, "open", lambda name, flags, *a: real_open(str(fifo), flags, *a))
    assert _code(_no_hang, read_limited_text, p) == 112


def test_bom_is_stripped_by_default_and_kept_on_request(tmp_path):
    p = tmp_path / "c.toml"
    p.write_bytes(b"\xef\xbb\xbf[cell]\n")
    assert read_limited_text(p) == "[cell]\n"
    assert read_limited_text(p, keep_bom=True) == "\ufeff[cell]\n"


def test_overlong_line_is_refused(tmp_path):
    p = tmp_path / "x.prg"
    p.write_text("ok\n" + "x" * 5000 + "\n")
    with pytest.raises(WspcError) as ei:
        read_limited_text(p, max_line_chars=4096, too_large_code=407)
    assert ei.value.code == 407 and ei.value.line == 2
    assert read_limited_text(p, max_line_chars=5000).endswith("x\n")


# ---- output side -----------------------------------------------------------------------------

def test_output_fifo_is_refused_not_opened(tmp_path):
    fifo = tmp_path / "out.prg"
    os.mkfifo(fifo)
    assert _code(_no_hang, atomic_write_text, fifo, "x") == 112
    assert os.path.exists(fifo) and not os.path.isfile(fifo)


def test_output_character_device_is_refused():
    st = os.stat("/dev/null")
    assert _code(check_output_target, "/dev/null") == 112
    assert os.stat("/dev/null").st_rdev == st.st_rdev


def test_output_empty_path_is_e114():
    assert _code(check_output_target, "") == 114
    assert _code(atomic_write_text, "", "x") == 114


def test_output_symlink_is_written_through_to_its_target(tmp_path):
    real = tmp_path / "real.prg"
    real.write_text("old")
    link = tmp_path / "link.prg"
    link.symlink_to("real.prg")
    atomic_write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == "real.prg"
    assert real.read_text() == "new"


def test_output_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "link.prg"
    link.symlink_to(tmp_path / "new.prg")
    atomic_write_text(link, "new")
    assert link.is_symlink() and (tmp_path / "new.prg").read_text() == "new"


def test_output_symlink_loop_is_e113(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.symlink_to(b)
    b.symlink_to(a)
    assert _code(atomic_write_text, a, "x") == 113


def test_output_that_is_an_input_is_refused(tmp_path):
    cell = tmp_path / "cell.toml"
    cell.write_text("[cell]\n")
    hard = tmp_path / "hard.toml"
    os.link(cell, hard)
    soft = tmp_path / "soft.toml"
    soft.symlink_to(cell)
    for target in (cell, hard, soft, tmp_path / "." / "cell.toml"):
        assert _code(atomic_write_text, target, "x", inputs=[cell]) == 115
    assert cell.read_text() == "[cell]\n"
    atomic_write_text(tmp_path / "other.toml", "x", inputs=[cell, tmp_path / "missing"])


def test_output_suffix_checked_before_writing(tmp_path):
    p = tmp_path / "out.txt"
    assert _code(check_output_target, p, suffixes=(".png", ".svg")) == 116
    assert _code(atomic_write_text, p, "x", suffixes=(".png",)) == 116
    assert not p.exists()
    assert check_output_target(tmp_path / "OUT.PNG", suffixes=(".png",)) == str(tmp_path / "OUT.PNG")


def test_output_folder_missing_is_e100(tmp_path):
    assert _code(check_output_target, tmp_path / "nope" / "x.prg") == 100


# ---- through the commands (a FIFO once hung every one of them) --------------------------------

def _cli_no_hang(argv):
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[2]
    code = "import sys; from planner.cli import main; sys.exit(main(sys.argv[1:]))"
    p = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": str(root)})
    return p.returncode, p.stderr


def test_cli_fifo_as_workspace_set_cell_and_program_is_e112(tmp_path):
    from pathlib import Path
    spec = str(Path(__file__).resolve().parents[2] / "configs" / "spec_example.xml")
    fifo = tmp_path / "set.xml"
    os.mkfifo(fifo)
    cell = tmp_path / "cell.toml"
    cell.write_text('[cell]\nworkspaces = "set.xml"\n')
    for argv in (["validate", str(fifo)], ["validate", str(cell)], ["check", spec, str(fifo)]):
        code, err = _cli_no_hang(argv)
        assert code == 2 and "E112" in err and "Traceback" not in err, (argv, err)
