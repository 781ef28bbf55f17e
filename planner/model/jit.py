"""The one lazy numba loader behind the compiled kernels (legality, IK, collision).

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

Each module keeps its own switch (``_KERNEL``: the compiled entry point, or None), which the
tests set to None to force the reference path.
"""
from __future__ import annotations

import threading
from typing import Callable, Iterable

__all__ = ["compile_globals", "fma_intrinsic", "numba_or_none"]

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
