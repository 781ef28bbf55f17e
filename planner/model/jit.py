"""The one lazy numba loader behind the compiled kernels (legality, routing, IK, collision).

Every compiled kernel of the product follows one pattern, written here once:

* numba is imported on first use, never at import time: importing a layer (and every CLI
  command that never needs a kernel) must not pay numba's start-up (~0.3–0.5 s);
* the kernel's module keeps plain Python functions as its source of truth; loading replaces
  them *in the module's globals*, callees first, by their ``numba.njit(cache=True, nogil=True)``
  versions — numba resolves a callee among the module's globals when it compiles the caller,
  so a caller compiled after its callees calls the compiled callees;
* ``cache=True``: the first load after an install compiles (seconds) and writes the machine
  code to numba's cache (next to the module, or numba's user-wide directory when the install
  is read-only); later processes load it (well under a second);
* no ``fastmath`` anywhere: reassociation or "no NaN" assumptions could flip a verdict on a
  face or change a bound; ``parallel=False``: callers make many small calls on shared machines;
* a module is compiled once per process (a lock makes concurrent first calls — batch threads —
  compile it once); without numba (a dependency, but an install may lack it) the caller keeps
  its reference path.

The module-level part (the "compile on first use" state, ``loaded()``, ``warm()``,
``worth_it(work)``) is one ``Kernel`` handle per module. Each module keeps its own switch in its
globals (``_KERNEL``: the compiled entry point, or None), which its functions read and which the
tests set to None to force the reference path.
"""
from __future__ import annotations

import threading
from typing import Callable, Iterable

__all__ = ["Kernel", "compile_globals", "fma_intrinsic", "numba_or_none"]

_LOCK = threading.RLock()
#: the imported numba module, False when it cannot be imported, None before the first try
_NUMBA = None
#: the module globals already compiled (by id of the dict: a module's globals live as long as it)
_DONE: set[int] = set()


def numba_or_none():
    """numba, imported now if need be; None when it cannot be imported."""
    global _NUMBA
    if _NUMBA is None:
        with _LOCK:
            if _NUMBA is None:
                try:
                    import numba
                except ImportError:
                    _NUMBA = False
                else:
                    _NUMBA = numba
    return _NUMBA or None


def compile_globals(g: dict, names: Iterable[str], *, inline: Iterable[str] = (),
                    prepare: Callable[[object], dict] | None = None, **options) -> bool:
    """Replace ``g[name]`` for each of ``names`` (in order: callees first) by its compiled
    version; once per module. ``inline`` names are compiled with ``inline="always"``;
    ``prepare(numba)`` returns extra globals to set first (an intrinsic the loops call, say);
    ``options`` go to every ``numba.njit`` (``error_model="numpy"``, say).
    Returns False (and changes nothing) when numba cannot be imported."""
    numba = numba_or_none()
    if numba is None:
        return False
    with _LOCK:
        if id(g) in _DONE:
            return True
        if prepare is not None:
            g.update(prepare(numba))
        always = set(inline)
        for name in names:
            opts = dict(options, inline="always") if name in always else options
            g[name] = numba.njit(cache=True, nogil=True, **opts)(g[name])
        _DONE.add(id(g))
    return True


def fma_intrinsic(numba) -> dict:
    """``prepare`` for ``compile_globals``: ``{"_fma": fma}``, LLVM's fused multiply-add (one
    rounding: what the BLAS kernels do in a dot product) for the loops that must reproduce
    numpy's matrix products bit for bit (``robot.collision_kernel``, ``routing.build_kernel``)."""
    from numba.core import types
    from numba.extending import intrinsic

    @intrinsic
    def fma(typingctx, a, b, c):  # pragma: no cover - compiled
        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return types.float64(types.float64, types.float64, types.float64), codegen

    return {"_fma": fma}


class Kernel:
    """The "compile on first use" state of one kernel module, kept in the module's globals ``g``.

    ``load()`` compiles the module's loops (``compile_globals``) and usually makes tiny calls
    that load the machine code now rather than in the first real query; it returns None when
    numba cannot be imported, else the globals to set: ``_KERNEL`` (the switch: the entry
    point, or any true value for a module of many entry points) and other compiled handles the
    module's functions read (``_CONTAINS``, say). The switch is set last: a reader that finds
    it set finds the others set. ``smoke()``, if given, makes the tiny calls after the globals
    are set (for tiny calls through the module's public functions, which read the switch).

    The module exports the bound methods under its own names (``loaded = _K.loaded``, ...);
    ``min_work`` is the work (the unit is the module's: pairs, boxes, memberships) from which
    ``worth_it`` loads the kernel in a process that has not loaded it. ``sticky``: after a
    failed load (no numba) ``get`` returns None without trying again, until ``_FAILED`` is
    reset (tests set it to switch a module's kernels off for good).

    No lock of its own, as before the handle: ``compile_globals``' lock makes concurrent first
    calls (batch threads) compile once; two threads may both make the tiny calls (harmless).
    """

    __slots__ = ("_g", "_load", "_smoke", "min_work", "_sticky")

    def __init__(self, g: dict, load: Callable[[], dict | None], *,
                 smoke: Callable[[], object] | None = None, min_work: int | None = None,
                 sticky: bool = False):
        self._g, self._load, self._smoke = g, load, smoke
        self.min_work, self._sticky = min_work, sticky
        g.setdefault("_KERNEL", None)
        if sticky:
            g.setdefault("_FAILED", False)

    def get(self):
        """The switch (the compiled entry point), loading the kernel now if need be; None
        when numba cannot be imported."""
        g = self._g
        kernel = g["_KERNEL"]
        if kernel is not None:
            return kernel
        if self._sticky and g["_FAILED"]:
            return None
        found = self._load()
        if found is None:
            if self._sticky:
                g["_FAILED"] = True
            return None
        found = dict(found)
        kernel = found.pop("_KERNEL")
        g.update(found)
        g["_KERNEL"] = kernel
        if self._smoke is not None:
            self._smoke()
        return kernel

    def loaded(self) -> bool:
        """Is the kernel loaded in this process already (no import, no compile)?"""
        return self._g["_KERNEL"] is not None

    def warm(self) -> bool:
        """Load (or compile, once after an install) the kernel now; True if available. For
        long-running processes (batch workers, benchmarks) that make many small calls."""
        return self.get() is not None

    def worth_it(self, work: int) -> bool:
        """Use the kernel for this much work? True when it is loaded already, or when the work
        (at least ``min_work``) pays for loading it and numba is importable."""
        if self._g["_KERNEL"] is not None:
            return True
        return work >= self.min_work and self.get() is not None
