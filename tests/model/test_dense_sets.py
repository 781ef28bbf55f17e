"""A set raised far past 16 workspaces (``--max-workspaces``) stays bounded in memory (issue 16:
a dense set once needed 7.2 GB). Measured with tracemalloc (numpy reports its buffers to it);
the pairs are checked against an independent oracle: for axis-aligned boxes, intersection is
interval overlap on every axis."""
from __future__ import annotations

import tracemalloc

import numpy as np

from planner.model.workspace import Workspace, WorkspaceSet


def _dense_set(n: int) -> WorkspaceSet:
    rng = np.random.default_rng(16)
    ws = [Workspace(i, (float(rng.uniform(0, 50)), float(rng.uniform(0, 50)), 0.0, 0.0, 0.0, 0.0),
                    (100.0, 100.0, 100.0), 5.0) for i in range(1, n + 1)]
    return WorkspaceSet(tuple(ws))


def test_dense_set_intersections_are_bounded_in_memory_and_exact():
    n = 700  # every pair overlaps: 244,650 pairs
    wset = _dense_set(n)
    tracemalloc.start()
    try:
        pairs = wset.intersecting_pairs
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(pairs) == n * (n - 1) // 2
    # unblocked, the separating-axis temporaries alone were ~1 kB per pair (0.44 GB here; 32 MB in blocks)
    assert peak < 150 * 2**20, f"peak {peak / 2**20:.0f} MiB"


def test_blocked_pairs_equal_the_interval_oracle():
    rng = np.random.default_rng(3)
    ws = [Workspace(i, (float(rng.uniform(0, 2000)), float(rng.uniform(0, 2000)), float(rng.uniform(0, 300)),
                        0.0, 0.0, 0.0), tuple(float(x) for x in rng.uniform(20, 300, 3)), 5.0)
          for i in range(1, 400)]
    wset = WorkspaceSet(tuple(ws))
    lo = np.array([w.origin[:3] for w in ws])
    hi = lo + np.array([w.dimensions for w in ws])
    overlap = np.all((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :]), axis=2)
    want = [(ws[a].number, ws[b].number) for a, b in zip(*np.nonzero(np.triu(overlap, 1)))]
    assert list(wset.intersecting_pairs) == sorted(want)
