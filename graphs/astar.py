"""A* over a CSR point graph plus a query's start and goal, weights = straight distances.

One source for two runtimes: ``astar_csr`` is plain Python over indexable sequences (lists or
numpy arrays) and is also the function ``planner.routing.fastsearch`` compiles with numba —
so the interpreted and the compiled search are the same algorithm, with the same tie-breaking
(heap items ``(f, node)``: equal f, the smaller node id first), and give the same path.

Nodes ``0 .. n-1`` are the graph's; ``n`` is the start, ``n + 1`` the goal. Positions
``px, py, pz`` hold ``n + 2`` coordinates (mm) each. The weight of an edge is the distance of
its ends, the heuristic the distance to the goal: admissible and consistent (triangle
inequality), so the first time the goal is popped its path is shortest.
"""
from __future__ import annotations

import heapq
import math

__all__ = ["astar_csr"]


def astar_csr(indptr, indices, px, py, pz, blocked_e, blocked_n, s_nbr, g_in, direct, n,
              dist, parent, closed):
    """Shortest path start -> goal; returns the number of nodes on it (0: none).

    Parameters
    ----------
    indptr, indices : CSR of the graph (n + 1,), (E,)
    px, py, pz : (n + 2,) float, node positions (start at n, goal at n + 1)
    blocked_e : (E,) bool, hidden edges
    blocked_n : (n + 2,) bool, hidden nodes (every edge into them is hidden)
    s_nbr : node ids the start has an edge to
    g_in : (n,) bool, which nodes have an edge to the goal
    direct : bool, an edge start -> goal
    n : number of graph nodes
    dist, parent, closed : (n + 2,) work arrays, filled with inf, -1, False by the caller;
        on return ``parent`` holds the path backwards from the goal (``parent[n] == -1``).
    """
    start = n
    goal = n + 1
    gx = px[goal]
    gy = py[goal]
    gz = pz[goal]
    dist[start] = 0.0
    heap = [(math.sqrt((px[start] - gx) ** 2 + (py[start] - gy) ** 2 + (pz[start] - gz) ** 2),
             start)]
    while len(heap) > 0:
        item = heapq.heappop(heap)
        u = item[1]
        if closed[u]:
            continue
        closed[u] = True
        if u == goal:
            count = 1
            v = goal
            while parent[v] != -1:
                v = parent[v]
                count += 1
            return count
        du = dist[u]
        ux = px[u]
        uy = py[u]
        uz = pz[u]
        if u == start:
            for j in range(len(s_nbr)):
                v = s_nbr[j]
                if blocked_n[v] or closed[v]:
                    continue
                nd = du + math.sqrt((px[v] - ux) ** 2 + (py[v] - uy) ** 2 + (pz[v] - uz) ** 2)
                if nd < dist[v]:
                    dist[v] = nd
                    parent[v] = u
                    h = math.sqrt((px[v] - gx) ** 2 + (py[v] - gy) ** 2 + (pz[v] - gz) ** 2)
                    heapq.heappush(heap, (nd + h, v))
            if direct and not blocked_n[goal]:
                nd = du + math.sqrt((gx - ux) ** 2 + (gy - uy) ** 2 + (gz - uz) ** 2)
                if nd < dist[goal]:
                    dist[goal] = nd
                    parent[goal] = u
                    heapq.heappush(heap, (nd, goal))
            continue
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if blocked_e[e] or blocked_n[v] or closed[v]:
                continue
            nd = du + math.sqrt((px[v] - ux) ** 2 + (py[v] - uy) ** 2 + (pz[v] - uz) ** 2)
            if nd < dist[v]:
                dist[v] = nd
                parent[v] = u
                h = math.sqrt((px[v] - gx) ** 2 + (py[v] - gy) ** 2 + (pz[v] - gz) ** 2)
                heapq.heappush(heap, (nd + h, v))
        if g_in[u] and not blocked_n[goal]:
            nd = du + math.sqrt((gx - ux) ** 2 + (gy - uy) ** 2 + (gz - uz) ** 2)
            if nd < dist[goal]:
                dist[goal] = nd
                parent[goal] = u
                heapq.heappush(heap, (nd, goal))
    return 0
