"""The support function of the mesh parts, compiled by numba: the inner loop of the collision
check's projection bound (``collision._separation``).

Same arithmetic as the numpy reference (``collision._support_local``: one BLAS product of the
directions with the hull's vertices, then the largest or smallest entry per direction): each
dot product ``u . x`` is the chain ``fma(u2, x2, fma(u1, x1, fma(u0, x0, 0)))``, the order in
which OpenBLAS's FMA kernels (Haswell and later) accumulate a product of inner dimension 3, so on
those machines the two paths are bit-identical (tests/robot/test_collision_kernel.py compares
them); elsewhere they agree to rounding (1e-13 mm), as the compiled and the numpy forward
kinematics do. The loop allocates nothing: no (rows, 4, vertices) temporary, no numpy call per
part, ~5x faster than the reference on the example cell.

Loaded like ``ik_kernel``: numba is imported lazily and the loop compiled with ``cache=True``
(once after an install, then loaded from numba's cache), and the collision check uses it only in
a process that loaded the compiled IK (``ik_kernel.loaded()``: a long-running one, which has
paid for numba's import already), so that a one-off command does not. No fastmath.

Units: mm. Inputs: directions ``ul`` (r, d, 3) in each row's part frame, ``part`` (r,) int64,
the rows from ``first_b`` on seen along -u; the mesh parts' hull vertices in one padded array
``V`` (nparts, maxv, 3) with their counts ``nv`` (nparts,) (0: not a mesh, the row is skipped).
Output ``out`` (r, d): max over the vertices of u . x (rows before ``first_b``), minus the min
(the others).
"""
from __future__ import annotations

import numpy as np

__all__ = ["get", "loaded", "support_meshes", "warm"]

_KERNEL = None
_FAILED = False


def _build():
    """Compile (or load from the cache) the loop; None when numba cannot be imported."""
    global _KERNEL, _FAILED
    if _KERNEL is not None or _FAILED:
        return _KERNEL
    try:
        import numba
        from numba.core import types
        from numba.extending import intrinsic
    except ImportError:  # numba is a dependency; without it the numpy reference is used
        _FAILED = True
        return None

    @intrinsic
    def fma(typingctx, a, b, c):  # pragma: no cover - compiled
        # LLVM's fused multiply-add, one rounding: what the BLAS kernels do for a dot product
        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return types.float64(types.float64, types.float64, types.float64), codegen

    @numba.njit(cache=True, nogil=True)
    def _support(ul, part, first_b, V, nv, out):  # pragma: no cover - compiled
        for r in range(ul.shape[0]):
            p = part[r]
            n = nv[p]
            if n == 0:
                continue
            for d in range(ul.shape[1]):
                a0, a1, a2 = ul[r, d, 0], ul[r, d, 1], ul[r, d, 2]
                if r >= first_b:
                    lo = np.inf
                    for v in range(n):
                        x = fma(a2, V[p, v, 2], fma(a1, V[p, v, 1], fma(a0, V[p, v, 0], 0.0)))
                        if x < lo:
                            lo = x
                    out[r, d] = -lo
                else:
                    hi = -np.inf
                    for v in range(n):
                        x = fma(a2, V[p, v, 2], fma(a1, V[p, v, 1], fma(a0, V[p, v, 0], 0.0)))
                        if x > hi:
                            hi = x
                    out[r, d] = hi

    _KERNEL = _support
    return _KERNEL


def loaded() -> bool:
    """True once the loop is compiled or loaded (``warm()`` or ``get()``)."""
    return _KERNEL is not None


def get():
    """The compiled loop (compiling or loading it now), or None without numba."""
    kernel = _build()
    if kernel is not None and not _SMOKED[0]:
        _SMOKED[0] = True
        _smoke(kernel)
    return kernel


_SMOKED = [False]


def warm() -> bool:
    """Load (or compile, once after an install) the loop now; True if available."""
    return get() is not None


def _smoke(kernel) -> None:
    """A tiny call: numba compiles or loads on the first call, with these exact types."""
    kernel(np.zeros((1, 1, 3)), np.zeros(1, np.int64), 1, np.zeros((1, 1, 3)), np.ones(1, np.int64),
           np.zeros((1, 1)))


def support_meshes(ul: np.ndarray, part: np.ndarray, first_b: int, V: np.ndarray, nv: np.ndarray,
                   out: np.ndarray) -> None:
    """Fill ``out`` (r, d) at the mesh rows (module doc); ``get()`` must have returned the loop."""
    _KERNEL(np.ascontiguousarray(ul, dtype=np.float64), np.ascontiguousarray(part, dtype=np.int64),
            int(first_b), V, nv, out)
