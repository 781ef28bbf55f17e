"""Exact batched straight-move legality vs dense 1 mm sampling (vectorised numpy, to be fair).

``legality_us_per_segment`` is the public ``segments_inside`` (the compiled kernel, loaded
before timing: its one-off load is ``legality_kernel_load_s``); the numpy reference it replaced
is timed in the same run (``legality_reference_us_per_segment``) and compared verdict by
verdict (``legality_kernel_disagreements``). ``legality_small_call_us``: one call with 8
segments, as the router's re-check makes; ``legality_small_verdicts_us`` the same through
``straight_verdicts`` (inside + transfer links, what the router and the checker call).
``legality_kernel_speedup_vs_s3``: the kernel alone (inside + links) against the session-3
kernel frozen in ``baselines/legality_kernel_s3.py``, alternating on the same segments.

Set scale (issue 17, 16-workspace limit relaxed as the other scaling figures do):
``set_pairs_ms_10000`` is ``WorkspaceSet.intersecting_pairs`` on a fresh 10,000-box random set
(broad phase + exact SAT); its same-run baseline is the brute force, every pair through the
exact SAT, at 1,000 boxes (``set_pairs_bruteforce_ms_1000``, against
``set_pairs_ms_1000`` on the same set, with ``set_pairs_disagreements_1000``).
``set_links_ms_10000`` is ``WorkspaceSet.links``, ``random_set_ms_10000`` the generator.
"""
from __future__ import annotations

import time

import numpy as np

from planner.model import geometry as geo
from planner.model.random_sets import random_workspace_set
from planner.model.workspace import WorkspaceSet
from planner.rules import legality, legality_kernel

from .harness import best_time


def dense_inside(wset, p0, p1, step_mm: float = 1.0, chunk: int = 256) -> np.ndarray:
    """Baseline: sample every segment every ``step_mm`` and test every sample against every box."""
    out = np.empty(len(p0), dtype=bool)
    lengths = np.linalg.norm(p1 - p0, axis=1)
    for s in range(0, len(p0), chunk):
        a, b, L = p0[s:s + chunk], p1[s:s + chunk], lengths[s:s + chunk]
        k = int(np.ceil(L.max() / step_mm)) + 1
        t = np.linspace(0.0, 1.0, k)
        pts = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]  # (c, k, 3)
        hit = geo.points_in_boxes(pts.reshape(-1, 3), wset.origins, wset.rotations, wset.dims,
                                  wset.surface_eps).any(axis=1).reshape(len(a), k)
        out[s:s + chunk] = hit.all(axis=1)
    return out


def random_segments(wset, rng, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Segments between random points of random workspaces (so many are legal, many not)."""
    i = rng.integers(0, len(wset), size=(n, 2))
    u = rng.random((n, 2, 3)) * wset.dims[i]
    pts = np.einsum("nskj,nsj->nsk", wset.rotations[i], u) + wset.origins[i]
    return pts[:, 0], pts[:, 1]


def run(quick: bool) -> dict:
    rng = np.random.default_rng(7)
    wset = random_workspace_set(rng, 16, rotated=True)
    n = 100_000
    p0, p1 = random_segments(wset, rng, n)
    t_load = time.perf_counter()
    legality_kernel.warm()
    t_load = time.perf_counter() - t_load
    t_exact = best_time(lambda: legality.segments_inside(wset, p0, p1), repeat=2 if quick else 5)
    t_ref = best_time(lambda: legality.segments_inside_reference(wset, p0, p1),
                      repeat=1 if quick else 3)
    fast_all = legality.segments_inside(wset, p0, p1)
    ref_all = legality.segments_inside_reference(wset, p0, p1)
    s3 = kernel_vs_s3(wset, p0, p1, repeat=3 if quick else 7)
    reps = 200 if quick else 2000
    # Best of 7: a small call is tens of us, so a busy moment of the shared machine is a
    # large part of one round.
    t_small = best_time(lambda: [legality.segments_inside(wset, p0[:8], p1[:8]) for _ in range(reps)],
                        repeat=7) / reps
    t_small_v = best_time(lambda: [legality.straight_verdicts(wset, p0[:8], p1[:8])
                                   for _ in range(reps)], repeat=7) / reps
    t_small_ref = best_time(lambda: [legality.segments_inside_reference(wset, p0[:8], p1[:8])
                                     for _ in range(reps)], repeat=7) / reps
    n_dense = 1_000 if quick else 5_000
    t_dense = best_time(lambda: dense_inside(wset, p0[:n_dense], p1[:n_dense]), repeat=1 if quick else 3)
    exact = legality.segments_inside(wset, p0[:n_dense], p1[:n_dense])
    dense = dense_inside(wset, p0[:n_dense], p1[:n_dense])
    us_exact = t_exact / n * 1e6
    us_dense = t_dense / n_dense * 1e6
    return {
        "legality_us_per_segment": round(us_exact, 3),
        "legality_reference_us_per_segment": round(t_ref / n * 1e6, 3),
        "legality_kernel_speedup_vs_reference": round(t_ref / t_exact, 1),
        "legality_kernel_disagreements": int((fast_all != ref_all).sum()),
        "legality_kernel_load_s": round(t_load, 2),
        "legality_kernel_s3_us_per_segment": round(s3["s3_us"], 3),
        "legality_kernel_speedup_vs_s3": round(s3["s3_us"] / s3["ours_us"], 2),
        "legality_kernel_s3_disagreements": s3["disagreements"],
        "legality_small_call_us": round(t_small * 1e6, 1),
        "legality_small_call_reference_us": round(t_small_ref * 1e6, 1),
        "legality_small_call_speedup_vs_reference": round(t_small_ref / t_small, 1),
        "legality_small_verdicts_us": round(t_small_v * 1e6, 1),
        "legality_dense_us_per_segment": round(us_dense, 1),
        "legality_speedup_vs_dense": round(us_dense / us_exact, 1),
        "legality_verdicts_compared": n_dense,
        "legality_verdict_disagreements": int((exact != dense).sum()),
        "legality_legal_fraction": round(float(exact.mean()), 3),
        **set_scale(quick),
    }


def kernel_vs_s3(wset, p0, p1, *, repeat: int) -> dict:
    """Our compiled kernel against the session-3 kernel (``baselines/legality_kernel_s3.py``),
    both called directly on their own packed arrays (inside + links, one call per 100,000
    segments), alternating, best of ``repeat``; and verdict by verdict."""
    from .baselines import legality_kernel_s3 as k3

    k3.warm()
    legality_kernel.warm()
    a = np.ascontiguousarray(p0)
    b = np.ascontiguousarray(p1)
    box_args = (wset.origins, wset.rotations, wset.dims, wset.surface_eps, wset.tolerances)
    active = np.ones(len(wset), dtype=np.bool_)
    ours = (legality_kernel.pack_boxes(*box_args), legality_kernel.pack_links(*wset.link_arrays))
    base = (k3.pack_boxes(*box_args), k3.pack_links(*wset.link_arrays))
    t_ours = t_s3 = float("inf")
    for _ in range(repeat):
        t_ours = min(t_ours, best_time(lambda: legality_kernel.straight_verdicts_compiled(
            a, b, ours[0], active, ours[1]), repeat=1))
        t_s3 = min(t_s3, best_time(lambda: k3.straight_verdicts_compiled(
            a, b, base[0], active, base[1]), repeat=1))
    v_ours = legality_kernel.straight_verdicts_compiled(a, b, ours[0], active, ours[1])
    v_s3 = k3.straight_verdicts_compiled(a, b, base[0], active, base[1])
    return {"ours_us": t_ours / len(a) * 1e6, "s3_us": t_s3 / len(a) * 1e6,
            "disagreements": int((v_ours != v_s3).any(axis=0).sum())}


def _fresh(wset: WorkspaceSet) -> WorkspaceSet:
    """The same workspaces in a new set object: nothing cached (pairs, links, arrays)."""
    return WorkspaceSet(wset.workspaces, wset.convention)


def _brute_force_pairs(wset: WorkspaceSet, block: int = 50_000) -> tuple:
    """Every pair through the exact SAT ``geo.boxes_intersect`` (equal to the world-frame
    definition on every pair, tests/model/test_geometry.py), in blocks: no broad phase."""
    ia, ib = np.triu_indices(len(wset), 1)
    o, R, d = wset.origins, wset.rotations, wset.dims
    hit = np.concatenate([geo.boxes_intersect(o[ia[k:k + block]], R[ia[k:k + block]],
                                              d[ia[k:k + block]], o[ib[k:k + block]],
                                              R[ib[k:k + block]], d[ib[k:k + block]])
                          for k in range(0, len(ia), block)])
    nums = wset.numbers
    return tuple(sorted((nums[a], nums[b]) for a, b in zip(ia[hit].tolist(), ib[hit].tolist())))


def set_scale(quick: bool) -> dict:
    """The set's own computations at 1,000 and 10,000 workspaces (see the module docstring)."""
    rep = 2 if quick else 3
    t_gen = best_time(lambda: random_workspace_set(np.random.default_rng(10), 10_000), repeat=rep)
    big = random_workspace_set(np.random.default_rng(10), 10_000)
    _ = big.rotations  # the arrays are the set's, built once whatever asks first; not timed here
    t_pairs = best_time(lambda: _fresh_arrays(big).intersecting_pairs, repeat=rep)
    t_links = best_time(lambda: _fresh(big).links, repeat=rep)
    small = random_workspace_set(np.random.default_rng(11), 1_000)
    t_pairs_1k = best_time(lambda: _fresh_arrays(small).intersecting_pairs, repeat=rep)
    t0 = time.perf_counter()
    brute = _brute_force_pairs(small)
    t_brute = time.perf_counter() - t0
    fast = small.intersecting_pairs
    return {
        "set_pairs_ms_10000": round(t_pairs * 1e3, 1),
        "set_pairs_count_10000": len(big.intersecting_pairs),
        "set_pairs_ms_1000": round(t_pairs_1k * 1e3, 1),
        "set_pairs_bruteforce_ms_1000": round(t_brute * 1e3, 1),
        "set_pairs_speedup_vs_bruteforce_1000": round(t_brute / t_pairs_1k, 1),
        "set_pairs_disagreements_1000": len(set(brute) ^ set(fast)),
        "set_links_ms_10000": round(t_links * 1e3, 1),
        "random_set_ms_10000": round(t_gen * 1e3, 1),
    }


def _fresh_arrays(wset: WorkspaceSet) -> WorkspaceSet:
    """A fresh set that already holds ``wset``'s geometry arrays (origins, rotations, dims):
    the pair computation is timed, not the Euler conversion every set does once."""
    s = _fresh(wset)
    for name in ("origins", "rotations", "dims"):
        s.__dict__[name] = getattr(wset, name)
    return s
