"""The shared lazy numba loader (planner.model.jit): callees first, once per module, no numba."""
import importlib.util

import numba
import pytest

from planner.model import jit


def _module(tmp_path):
    """A module from a real file (numba's on-disk cache needs one to locate)."""
    path = tmp_path / "jit_probe.py"
    path.write_text("def twice(x):\n    return 2.0 * x\n\n\n"
                    "def caller(x):\n    return twice(x) + 1.0\n")
    spec = importlib.util.spec_from_file_location("jit_probe", path)
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


def test_compile_globals_replaces_callees_first_and_once(tmp_path):
    m = _module(tmp_path)
    plain = m.caller
    assert jit.compile_globals(m.__dict__, ("twice", "caller"))
    assert isinstance(m.caller, numba.core.registry.CPUDispatcher)
    assert isinstance(m.twice, numba.core.registry.CPUDispatcher)
    assert m.caller(3.0) == plain(3.0) == 7.0
    compiled = m.caller
    assert jit.compile_globals(m.__dict__, ("twice", "caller"))  # a second call: no-op
    assert m.caller is compiled


def test_without_numba_nothing_changes(monkeypatch, tmp_path):
    monkeypatch.setattr(jit, "_NUMBA", False)
    m = _module(tmp_path)
    plain = m.caller
    assert jit.numba_or_none() is None
    assert not jit.compile_globals(m.__dict__, ("twice", "caller"))
    assert m.caller is plain


@pytest.mark.parametrize("kernel", ["planner.rules.legality_kernel", "planner.robot.ik_kernel",
                                    "planner.robot.collision_kernel"])
def test_kernels_fall_back_without_numba(monkeypatch, kernel):
    """Each kernel module keeps its reference path when numba cannot be imported."""
    import importlib

    mod = importlib.import_module(kernel)
    monkeypatch.setattr(jit, "_NUMBA", False)
    monkeypatch.setattr(mod, "_KERNEL", None)
    assert mod._build() is None
