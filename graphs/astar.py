"""A* over a point graph given by memberships (``graphs.arrays``) plus a query's start and goal;
weights = straight distances.

One source for two runtimes: ``astar_members`` is plain Python over indexable sequences (lists
or numpy arrays) and is also the function ``planner.routing.fastsearch`` compiles with numba —
so the interpreted and the compiled search are the same algorithm, with the same tie-breaking
(heap items ``(f, node)``: equal f, the smaller node id first), and give the same path.

The neighbours of a node u are found, not stored: the members v of each workspace of u
(``u != v``, ``leave[u]``, ``arrive[v]``; memberships hidden by ``nw_ok`` / ``wn_ok`` are
skipped — a point moved out of a workspace), then u's transfers. A node met through two
workspaces is relaxed twice, harmlessly. Nodes ``0 .. n-1`` are the graph's; ``n`` is the start,
``n + 1`` the goal. The weight of an edge is the distance of its ends, the heuristic the
distance to the goal: admissible and consistent (triangle inequality), so the first time the
goal is popped its path is shortest.

``dist_to_goal`` is one Dijkstra backwards from the goal over the same edges: every node's exact
remaining length. Used as the heuristic of later searches on the same graph with edges or nodes
hidden (``astar_members_h``; the alternatives of a query, the classic k-shortest-paths trick), it
stays admissible and consistent — hiding edges only lengthens routes, and ``h(u) <= w(u, v) +
h(v)`` holds on every edge of the full graph, hence of any part of it — and it is much tighter
than the straight distance: a deviation search expands little more than the nodes whose detour
is shorter than the route it finds. A node that cannot reach the goal (``inf``) is never queued.
Bounded by a radius (``dist_to_goal``'s docstring), it settles only the nodes on some route at
most that long (A* towards the start) and bounds the rest below: still admissible and
consistent, the same lengths; as tight as the exact one for every search whose route is no
longer than the radius. Given the start's edges, it settles the start as well and gives the
first path (parent pointers), so a query with alternatives needs no forward search first.
A search hiding a cut (a node or edge every route needs) tests after some expansions whether
the goal's side is exhausted backwards (``astar_members_h``, ``cut_after``): "no path" without
expanding everything the start still reaches.

Moved points: after K points moved (the corners of a solved route; a moved point keeps only
the workspaces still holding it), ``hg`` of the graph G before the moves (nothing hidden) is
repaired instead of recomputed (``repair_h``). Edge weights are straight distances; the edges
between unmoved points are G's (unchanged, or hidden). For a moved point m_q (new position),
``h'(m_q) = c_q``: the least of ``w(m_q, v) + hg(v)`` over its out-edges to unmoved v (every
membership still holding it, its transfers, its edge to the goal) and of ``|m_q - m_r| + c_r``
over the other moved points (a fixpoint, at most K rounds). For an unmoved v,
``h'(v) = min(hg(v), min_q t_q(v))``, ``t_q(v) = max(|v - m_q| + c_q, hg(v) - s_q)``, where
``s_q`` is the largest ``hg(u) - |u - m_q| - c_q`` over the unmoved in-neighbours u of m_q
(how much m_q's new place can shorten a route of G). Consistent, ``h'(u) <= w(u, v) + h'(v)``
on every edge of the moved graph: u, v unmoved — ``hg``, ``hg - s_q`` and ``|. - m_q| + c_q``
each are (G's edge; triangle inequality), so are their max and min; u -> m_q —
``h'(u) <= t_q(u) <= |u - m_q| + c_q`` (both terms of the max, by ``s_q``'s definition);
m_q -> unmoved v — ``c_q <= w + hg(v)`` and ``c_q <= |m_q - m_r| + c_r <= w + |v - m_r| + c_r
<= w + t_r(v)``; m_q -> m_r — ``c_q <= |m_q - m_r| + c_r``. With ``h'(goal) = 0``, consistent
implies admissible (inf only where no route is left). Hiding edges keeps it consistent. The
``hg - s_q`` term keeps the bound tight away from the moved points, where the cone
``|v - m_q| + c_q`` alone would fall to about the straight distance.

Parent's workspaces: a workspace is a clique of its members, so expanding a node relaxes every
member of each of its workspaces — most of a search's work. The workspaces a node u shares with
its parent p (the node whose relaxation set u's final g) are skipped: p relaxed every v there,
``g(p) + |pv| <= g(p) + |pu| + |uv| = g(u) + |uv|`` (triangle inequality), so u cannot improve
any of them (strict ``<``; equality only for collinear p, u, v, where u's relaxation would lose
the tie anyway up to rounding). Valid for the parent only, whose g is final when it relaxes u;
not when hidden edges could hide p -> v but not u -> v. The backward search does the same with
the successor towards the goal. Same paths, about half the member visits.
"""
from __future__ import annotations

import heapq
import math

__all__ = ["astar_members", "astar_members_h", "dist_to_goal", "repair_h"]


def astar_members(nw_ptr, nw_slot, nw_ok, ws_ptr, ws_nodes, wn_ok, leave, arrive, t_ptr, t_dst,
                  px, py, pz, hidden_keys, blocked_n, s_nbr, g_in, direct, n,
                  dist, parent, closed):
    """``astar_members_h`` with the straight distance to the goal as heuristic (interpreted)."""
    return astar_members_h(nw_ptr, nw_slot, nw_ok, ws_ptr, ws_nodes, wn_ok, leave, arrive, t_ptr,
                           t_dst, px, py, pz, hidden_keys, blocked_n, s_nbr, g_in, direct, n,
                           dist, parent, closed, px, False, t_ptr, t_dst, 0, closed, t_dst,
                           [0] * (n + 3), [px[:0]] * 5)


def astar_members_h(nw_ptr, nw_slot, nw_ok, ws_ptr, ws_nodes, wn_ok, leave, arrive, t_ptr, t_dst,
                    px, py, pz, hidden_keys, blocked_n, s_nbr, g_in, direct, n,
                    dist, parent, closed, hg, use_hg, r_ptr, r_src, cut_after, seen, stack,
                    touched, mv):
    """Shortest path start -> goal; returns the number of nodes on it (0: none).

    Parameters
    ----------
    nw_ptr, nw_slot, ws_ptr, ws_nodes, leave, arrive, t_ptr, t_dst : ``PointArrays`` fields
    nw_ok, wn_ok : (M,) bool, which memberships count (node-major, workspace-major order)
    px, py, pz : (n + 2,) float, node positions mm (start at n, goal at n + 1)
    hidden_keys : sorted int keys ``u * (n + 2) + v`` of hidden edges between graph nodes
    blocked_n : (n + 2,) bool, hidden nodes (every edge into them is hidden)
    s_nbr : node ids the start has an edge to
    g_in : (n,) bool, which nodes have an edge to the goal
    direct : bool, an edge start -> goal
    n : number of graph nodes
    dist, parent, closed : (n + 2,) work arrays, filled with inf, -1, False by the caller;
        on return ``parent`` holds the path backwards from the goal (``parent[n] == -1``).
    hg, use_hg : with ``use_hg``, ``hg`` (n + 2,) mm is the heuristic (``dist_to_goal`` of a
        graph containing this one; inf: cannot reach the goal); else the straight distance.
    r_ptr, r_src : the transfers *into* each node (CSR, as ``dist_to_goal``), for the cut test
    cut_after : after this many expansions (then 4, 16 ... times as many) test whether the
        goal is cut off (``_cut_off``); 0: never. Only the time of a search that finds no
        path changes: the test proves "no path" or gives up, it never changes a path.
    seen, stack : (n + 2,) bool / int work arrays of the cut test (any contents; read only
        when ``cut_after`` > 0)
    touched : (n + 3,) int work array: ``touched[0]`` is incremented once per node whose
        ``dist`` this search sets (finite for the first time), listed in ``touched[1:]`` —
        the only entries of dist, parent, closed it changes, so that a caller reusing them
        resets those alone (``planner.routing.fastsearch``); the caller sets ``touched[0]``.
    mv : (5, K) float mm, rows mv_x, mv_y, mv_z, mv_c, mv_s (one argument: each costs
        numba's dispatch on every search); with ``use_hg`` only: the heuristic of node v is ``min(hg[v], min_q max(|v - mv_q| + mv_c[q], hg[v] - mv_s[q]))`` (K = 0:
        ``hg[v]``) — ``hg`` of the graph before K points moved to ``mv_q``, repaired for the
        moves (``repair_h``; module docstring, "Moved points").
    """
    start = n
    goal = n + 1
    m2 = n + 2
    nh = len(hidden_keys)
    any_hidden = nh > 0
    gx = px[goal]
    gy = py[goal]
    gz = pz[goal]

    t = touched[0] + 1
    touched[t] = start
    touched[0] = t
    dist[start] = 0.0
    h0 = math.sqrt((px[start] - gx) ** 2 + (py[start] - gy) ** 2 + (pz[start] - gz) ** 2)
    if use_hg:
        h0 = hg[start]
    heap = [(h0, start)]
    # Inner functions, so the hidden-edge test and the relaxation are written once for the
    # member loop and the transfer loop: numba compiles (inlines) closures called locally,
    # but could not call a plain module-level Python function.
    def hidden(u, v):
        key = u * m2 + v  # binary search in the sorted hidden keys
        lo = 0
        hi = nh
        while lo < hi:
            mid = (lo + hi) // 2
            if hidden_keys[mid] < key:
                lo = mid + 1
            else:
                hi = mid
        return lo < nh and hidden_keys[lo] == key

    mv_x = mv[0]
    mv_y = mv[1]
    mv_z = mv[2]
    mv_c = mv[3]
    mv_s = mv[4]
    n_mv = len(mv_x)

    def relax(u, v, du, ux, uy, uz):
        nd = du + math.sqrt((px[v] - ux) ** 2 + (py[v] - uy) ** 2 + (pz[v] - uz) ** 2)
        if nd < dist[v]:
            if use_hg:
                h = hg[v]
                h0v = h
                for q in range(n_mv):
                    hq = math.sqrt((px[v] - mv_x[q]) ** 2 + (py[v] - mv_y[q]) ** 2
                                   + (pz[v] - mv_z[q]) ** 2) + mv_c[q]
                    if hq < h and h0v < math.inf and mv_s[q] < math.inf:
                        b = h0v - mv_s[q]
                        if b > hq:
                            hq = b
                    if hq < h:
                        h = hq
                if h == math.inf:  # no way to the goal even in the full graph
                    return
            else:
                h = math.sqrt((px[v] - gx) ** 2 + (py[v] - gy) ** 2 + (pz[v] - gz) ** 2)
            if dist[v] == math.inf:
                t = touched[0] + 1
                touched[t] = v
                touched[0] = t
            dist[v] = nd
            parent[v] = u
            heapq.heappush(heap, (nd + h, v))

    def relax_goal(u, du, ux, uy, uz):
        # the edge u -> goal: relax's arithmetic with h = 0 (the goal's key is its length)
        nd = du + math.sqrt((gx - ux) ** 2 + (gy - uy) ** 2 + (gz - uz) ** 2)
        if nd < dist[goal]:
            if dist[goal] == math.inf:
                t = touched[0] + 1
                touched[t] = goal
                touched[0] = t
            dist[goal] = nd
            parent[goal] = u
            heapq.heappush(heap, (nd, goal))

    def cut_off(budget):
        # Whether the goal is provably cut off from the start: a search backwards from the
        # goal over (a superset of) this search's edges into each node — every membership
        # counts, the hidden edges and nodes are skipped — that ends (``budget`` nodes at most)
        # without meeting a node the forward search has reached (dist < inf; the start's
        # neighbours were all reached when it was expanded). A path start -> goal would be
        # walked backwards to such a node, so exhausting the goal's side proves there is none.
        # Why: a hidden cut node or edge (a pivot, a corridor) leaves a search with no path
        # that otherwise expands every node reachable from the start (~4 ms at 1,000 boxes),
        # while the goal's side is then usually a handful of nodes.
        if blocked_n[goal]:
            return True
        if direct:
            return False
        for v in range(m2):
            seen[v] = False
        top = 0
        for u in range(n):
            if g_in[u] and not blocked_n[u]:
                if dist[u] < math.inf:
                    return False
                seen[u] = True
                stack[top] = u
                top += 1
        visited = top
        if visited > budget:
            return False
        while top > 0:
            top -= 1
            v = stack[top]
            if arrive[v]:
                for j in range(nw_ptr[v], nw_ptr[v + 1]):
                    k = nw_slot[j]
                    for i in range(ws_ptr[k], ws_ptr[k + 1]):
                        u = ws_nodes[i]
                        if u == v or seen[u] or not leave[u] or blocked_n[u]:
                            continue
                        if any_hidden and hidden(u, v):
                            continue
                        if dist[u] < math.inf:
                            return False
                        seen[u] = True
                        stack[top] = u
                        top += 1
                        visited += 1
            for e in range(r_ptr[v], r_ptr[v + 1]):
                u = r_src[e]
                if seen[u] or blocked_n[u] or (any_hidden and hidden(u, v)):
                    continue
                if dist[u] < math.inf:
                    return False
                seen[u] = True
                stack[top] = u
                top += 1
                visited += 1
            if visited > budget:
                return False
        return True

    expanded = 0
    next_cut = cut_after
    while len(heap) > 0:
        item = heapq.heappop(heap)
        u = item[1]
        if closed[u]:
            continue
        closed[u] = True
        expanded += 1
        if next_cut > 0 and expanded == next_cut:
            # (a budget of a quarter of the expansions so far: a test that gives up costs at
            # most a third of the search's own work in all)
            if cut_off(expanded // 4):
                return 0
            next_cut = 4 * next_cut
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
                if not (blocked_n[v] or closed[v]):
                    relax(u, v, du, ux, uy, uz)
            if direct and not blocked_n[goal]:
                relax_goal(u, du, ux, uy, uz)
            continue
        if leave[u]:
            # The workspaces u shares with its parent p (a graph node that leaves, its
            # membership counting) were relaxed from p already: every v there has
            # dist[v] <= g(p) + |pv| <= g(p) + |pu| + |uv| = g(u) + |uv| (triangle
            # inequality), so relaxing them from u cannot improve v (module docstring,
            # "Parent's workspaces"). Not with hidden edges (p -> v may be hidden, u -> v not).
            p = parent[u]
            p_lo = 0
            p_hi = 0
            if p >= 0 and p < n and leave[p] and not any_hidden:
                p_lo = nw_ptr[p]
                p_hi = nw_ptr[p + 1]
            for j in range(nw_ptr[u], nw_ptr[u + 1]):
                if not nw_ok[j]:
                    continue
                k = nw_slot[j]
                shared = False
                for jj in range(p_lo, p_hi):
                    if nw_slot[jj] == k and nw_ok[jj]:
                        shared = True
                        break
                if shared:
                    continue
                for i in range(ws_ptr[k], ws_ptr[k + 1]):
                    v = ws_nodes[i]
                    if v == u or not wn_ok[i] or not arrive[v] or blocked_n[v] or closed[v]:
                        continue
                    if not (any_hidden and hidden(u, v)):
                        relax(u, v, du, ux, uy, uz)
        for e in range(t_ptr[u], t_ptr[u + 1]):
            v = t_dst[e]
            if blocked_n[v] or closed[v]:
                continue
            if not (any_hidden and hidden(u, v)):
                relax(u, v, du, ux, uy, uz)
        if g_in[u] and not blocked_n[goal]:
            relax_goal(u, du, ux, uy, uz)
    return 0


def dist_to_goal(nw_ptr, nw_slot, ws_ptr, ws_nodes, leave, arrive, r_ptr, r_src,
                 px, py, pz, g_in, n, out, closed, radius, s_in, direct, parent, factor):
    """Remaining length (mm) from the graph nodes to the goal (node ``n + 1``): a search
    backwards over the inside edges (u -> v needs ``leave[u]``, ``arrive[v]``, a common
    workspace), the transfers (``r_ptr``, ``r_src``: the transfers *into* each node, CSR) and
    the edges into the goal (``g_in``). Every membership counts (no moved points).

    It is A* towards the start (node n; heuristic ``s(u)`` = straight distance u -> start,
    consistent), so nodes settle in the order of ``f(u) = d(u) + s(u)``, the shortest route
    through u as far as is known, each with its exact length ``d(u)`` to the goal.

    radius : mm. When the next node to settle has ``f = R > radius``, the search stops: every
    node left has ``f >= R`` (A* order), so none lies on a start -> goal route of length
    <= radius; each gets the lower bound ``h(u) = max(t(u), R - s(u))`` (t: straight distance
    to the goal). ``h`` stays consistent, ``h(u) <= w(u, v) + h(v)`` on every edge: both
    settled, exact lengths; neither, t and ``R - s`` are each consistent (triangle
    inequality), so is their max; u settled, ``d(u) <= radius - s(u) < R - s(u) <=
    R - s(v) + w <= h(v) + w``; v settled, ``t(u) <= w + t(v) <= w + d(v)`` and ``R - s(u)
    <= d(u) <= w + d(v)``. A search whose route is no longer than ``radius`` expands the
    same nodes as with the exact lengths (g(u) + h(u) >= s(u) + R - s(u) > radius for every
    node left). ``inf``: every node settles (inf where the goal cannot be reached).

    out, closed : (n + 2,) work arrays filled with inf and False by the caller; on return
    ``out[v]`` as above, ``out[n + 1] == 0``.

    s_in, direct, parent, factor : the start's edges (s_in (n + 2,) bool: the nodes the start
    has an edge to; direct: an edge start -> goal) and a work array (n + 2,) int. With any of
    them the start is settled too, when its turn comes (f = its exact length L to the goal,
    the smallest f of all): ``out[n] = L`` and ``parent`` holds a shortest path, start first
    (``parent[n]``, ``parent[parent[n]]`` ... up to the goal, n + 1) — the first search of a
    query and its heuristic in one search, as the nodes it settles before the start are
    those a forward search would need anyway. ``factor`` > 0: the radius is then
    ``factor * L`` (fixed when the start settles; before, every f is at most L). Without
    them ``out[n]`` stays inf (the caller's), as before.
    Returns the number of nodes settled.
    """
    goal = n + 1
    gx = px[goal]
    gy = py[goal]
    gz = pz[goal]
    sx = px[n]
    sy = py[n]
    sz = pz[n]
    out[goal] = 0.0
    heap = [(0.0, goal)]
    heap.pop()
    for u in range(n):
        if g_in[u]:
            d = math.sqrt((px[u] - gx) ** 2 + (py[u] - gy) ** 2 + (pz[u] - gz) ** 2)
            if d < out[u]:
                out[u] = d
                parent[u] = goal
                heapq.heappush(heap, (d + math.sqrt((px[u] - sx) ** 2 + (py[u] - sy) ** 2
                                                    + (pz[u] - sz) ** 2), u))

    if direct:
        out[n] = math.sqrt((sx - gx) ** 2 + (sy - gy) ** 2 + (sz - gz) ** 2)
        parent[n] = goal
        heapq.heappush(heap, (out[n], n))

    def relax(u, v, dv, vx, vy, vz):
        ux = px[u]
        uy = py[u]
        uz = pz[u]
        nd = dv + math.sqrt((ux - vx) ** 2 + (uy - vy) ** 2 + (uz - vz) ** 2)
        if nd < out[u]:
            out[u] = nd
            parent[u] = v
            heapq.heappush(heap, (nd + math.sqrt((ux - sx) ** 2 + (uy - sy) ** 2
                                                 + (uz - sz) ** 2), u))

    reached = 0
    while len(heap) > 0:
        item = heapq.heappop(heap)
        v = item[1]
        if closed[v]:
            continue
        if v == n:  # the start: its exact length, and the radius when relative to it
            closed[v] = True
            if factor > 0.0:
                radius = factor * out[n]
            continue
        if item[0] > radius:
            R = item[0]  # the smallest f left (docstring): the bound of every node left
            for u in range(n):
                if not closed[u]:
                    ux = px[u]
                    uy = py[u]
                    uz = pz[u]
                    t = math.sqrt((ux - gx) ** 2 + (uy - gy) ** 2 + (uz - gz) ** 2)
                    b = R - math.sqrt((ux - sx) ** 2 + (uy - sy) ** 2 + (uz - sz) ** 2)
                    out[u] = t if t > b else b
            return reached
        closed[v] = True
        reached += 1
        dv = out[v]
        vx = px[v]
        vy = py[v]
        vz = pz[v]
        if s_in[v] and not closed[n]:
            nd = dv + math.sqrt((sx - vx) ** 2 + (sy - vy) ** 2 + (sz - vz) ** 2)
            if nd < out[n]:
                out[n] = nd
                parent[n] = v
                heapq.heappush(heap, (nd, n))
        if arrive[v]:
            # (the workspaces v shares with its successor p towards the goal were relaxed
            # from p: out[u] <= |up| + out[p] <= |uv| + out[v]; as in ``astar_members_h``)
            p = parent[v]
            p_lo = 0
            p_hi = 0
            if p >= 0 and p < n and arrive[p]:
                p_lo = nw_ptr[p]
                p_hi = nw_ptr[p + 1]
            for j in range(nw_ptr[v], nw_ptr[v + 1]):
                k = nw_slot[j]
                shared = False
                for jj in range(p_lo, p_hi):
                    if nw_slot[jj] == k:
                        shared = True
                        break
                if shared:
                    continue
                for i in range(ws_ptr[k], ws_ptr[k + 1]):
                    u = ws_nodes[i]
                    if u != v and leave[u] and not closed[u]:
                        relax(u, v, dv, vx, vy, vz)
        for e in range(r_ptr[v], r_ptr[v + 1]):
            u = r_src[e]
            if not closed[u]:
                relax(u, v, dv, vx, vy, vz)
    return reached


def repair_h(nw_ptr, nw_slot, nw_ok, ws_ptr, ws_nodes, wn_ok, leave, arrive, t_ptr, t_dst,
             r_ptr, r_src, px, py, pz, g_in, n, h, ids, c, sig):
    """The heuristic of a graph whose points ``ids`` moved (module docstring, "Moved points").

    h : (n + 2,) mm, on entry ``dist_to_goal``'s array of the graph before the moves (nothing
        hidden); on return the moved points' entries are their c_q.
    ids : (K,) int, the moved graph nodes (< n), at their new positions in px, py, pz.
    nw_ok, wn_ok, g_in : the moved graph's memberships and edges into the goal (as
        ``astar_members_h``); a superset of the edges would do too (smaller c_q, still valid).
    r_ptr, r_src : the transfers into each node (CSR, as ``dist_to_goal``)
    c, sig : (K,) float work arrays; on return ``c[q]`` = c_q and ``sig[q]`` = s_q (module
        docstring).
    """
    goal = n + 1
    K = len(ids)
    for q in range(K):
        h[ids[q]] = -1.0  # (marks a moved point: its old bound is void, it comes in through c)
    for q in range(K):
        m = ids[q]
        mx = px[m]
        my = py[m]
        mz = pz[m]
        best = math.inf
        if g_in[m]:
            best = math.sqrt((mx - px[goal]) ** 2 + (my - py[goal]) ** 2 + (mz - pz[goal]) ** 2)
        if leave[m]:
            for j in range(nw_ptr[m], nw_ptr[m + 1]):
                if not nw_ok[j]:
                    continue
                k = nw_slot[j]
                for i in range(ws_ptr[k], ws_ptr[k + 1]):
                    v = ws_nodes[i]
                    if v == m or not wn_ok[i] or not arrive[v]:
                        continue
                    hv = h[v]
                    if 0.0 <= hv < best:
                        d = hv + math.sqrt((mx - px[v]) ** 2 + (my - py[v]) ** 2
                                           + (mz - pz[v]) ** 2)
                        if d < best:
                            best = d
        for e in range(t_ptr[m], t_ptr[m + 1]):
            v = t_dst[e]
            hv = h[v]
            if 0.0 <= hv < best:
                d = hv + math.sqrt((mx - px[v]) ** 2 + (my - py[v]) ** 2 + (mz - pz[v]) ** 2)
                if d < best:
                    best = d
        c[q] = best
    # c_q <= |m_q - m_r| + c_r: Bellman-Ford on the K moved points (settled in K - 1 rounds)
    for _ in range(K):
        changed = False
        for q in range(K):
            a = ids[q]
            for r in range(K):
                if r == q or c[r] >= c[q]:
                    continue
                b = ids[r]
                d = c[r] + math.sqrt((px[a] - px[b]) ** 2 + (py[a] - py[b]) ** 2
                                     + (pz[a] - pz[b]) ** 2)
                if d < c[q]:
                    c[q] = d
                    changed = True
        if not changed:
            break
    # s_q: the most an unmoved in-neighbour u of m_q gains through it, hg(u) - |u - m_q| - c_q
    for q in range(K):
        m = ids[q]
        if c[q] == math.inf:
            sig[q] = -math.inf  # (no route through m_q: its term is inf)
            continue
        mx = px[m]
        my = py[m]
        mz = pz[m]
        worst = -math.inf
        for j in range(nw_ptr[m], nw_ptr[m + 1]):
            if not nw_ok[j] or not arrive[m]:
                continue
            k = nw_slot[j]
            for i in range(ws_ptr[k], ws_ptr[k + 1]):
                u = ws_nodes[i]
                if u == m or not leave[u] or h[u] < 0.0:
                    continue
                d = h[u] - c[q] - math.sqrt((mx - px[u]) ** 2 + (my - py[u]) ** 2
                                            + (mz - pz[u]) ** 2)
                if d > worst:
                    worst = d
        for e in range(r_ptr[m], r_ptr[m + 1]):
            u = r_src[e]
            if h[u] < 0.0:
                continue
            d = h[u] - c[q] - math.sqrt((mx - px[u]) ** 2 + (my - py[u]) ** 2
                                        + (mz - pz[u]) ** 2)
            if d > worst:
                worst = d
        sig[q] = worst
    for q in range(K):
        h[ids[q]] = c[q]
