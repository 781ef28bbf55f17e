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


def _handle(results, **kw):
    """A Kernel over a fresh globals dict whose load returns ``results`` in turn (no numba)."""
    g = {"_KERNEL": None, "_FAILED": False}
    calls = []

    def load():
        calls.append("load")
        return results[calls.count("load") - 1]

    def smoke():
        calls.append(("smoke", g["_KERNEL"], g.get("_OTHER")))

    return g, calls, jit.Kernel(g, load, smoke=smoke, **kw)


def test_kernel_handle_loads_once_and_sets_the_switch_last():
    entry = object()
    g, calls, k = _handle([{"_KERNEL": entry, "_OTHER": 7}], min_work=10)
    assert not k.loaded()
    assert not k.worth_it(9) and calls == []  # too little work: no load
    assert k.worth_it(10) and k.loaded() and g["_KERNEL"] is entry and g["_OTHER"] == 7
    assert calls == ["load", ("smoke", entry, 7)]  # smoke after the globals are set
    assert k.get() is entry and k.warm() and k.worth_it(0)
    assert calls == ["load", ("smoke", entry, 7)]  # loaded once


def test_kernel_handle_without_numba_and_the_tests_switch():
    entry = object()
    g, calls, k = _handle([None, {"_KERNEL": entry}])
    assert k.get() is None and not k.loaded() and calls == ["load"] and not g["_FAILED"]
    assert k.warm() and g["_KERNEL"] is entry  # not sticky: tried again next time
    g2, calls2, k2 = _handle([None, {"_KERNEL": entry}], sticky=True)
    assert k2.get() is None and g2["_FAILED"] and k2.get() is None and calls2 == ["load"]
    # a test switching the kernel off (``_KERNEL = None``): the next get loads it again
    g3, calls3, k3 = _handle([{"_KERNEL": entry}, {"_KERNEL": entry}])
    assert k3.warm()
    g3["_KERNEL"] = None
    assert not k3.loaded() and k3.get() is entry and calls3.count("load") == 2


@pytest.mark.parametrize("kernel", ["planner.model.pairs_kernel", "planner.routing.bound_kernel",
                                    "planner.routing.build_kernel", "planner.routing.chain_socp",
                                    "planner.routing.emit_kernel", "planner.routing.fastsearch",
                                    "planner.routing.repair_kernel"])
def test_routing_kernels_load_and_fall_back(monkeypatch, kernel):
    """Every kernel module's handle: loaded by ``warm()`` (numba is a dependency), and without
    numba a switched-off module stays on its reference path."""
    import importlib

    mod = importlib.import_module(kernel)
    assert mod.warm() and mod._K.loaded() and mod._build() is not None
    monkeypatch.setattr(jit, "_NUMBA", False)
    monkeypatch.setattr(mod, "_KERNEL", None)
    monkeypatch.setattr(mod, "_FAILED", False, raising=False)
    assert mod._build() is None and not mod._K.loaded() and not mod.warm()
