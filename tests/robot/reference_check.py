"""The continuous check as it was before the branch-and-bound rewrite (session 3), kept as a
test-only reference: the new ``collision.check_leg`` must give the same verdicts outside the
tolerance band and figures within the report gap of this one (tests/robot/test_check_speed.py).
Depth-first bisection per step, then a best-first tightening heap; one configuration at a time
through ``collision._evaluate`` (Pinocchio FK per configuration, the global reach bound)."""
from __future__ import annotations

import heapq
import math

import numpy as np

from planner.robot.collision import LegCollision, Scene, _evaluate, _interval_bound
from planner.robot.kinematics import RobotModel


def reference_check_leg(scene: Scene, robot: RobotModel, q_path, margin_mm: float | None = None,
              options=None) -> LegCollision:
    """Continuous check of the joint path ``q_path`` (k, n) degrees (linear between samples).

    Refused (``ok=False``) when the distance of a pair anywhere on the path may be below its
    margin (obstacles: ``margin_mm``, default ``options.margin_mm``; self pairs:
    ``options.self_margin_mm``) by more than ``options.tolerance_mm``. Accepted legs carry the
    honest clearance figures (module doc). Returns a ``LegCollision``.
    """
    options = options or scene.options
    obst_margin = options.margin_mm if margin_mm is None else float(margin_mm)
    Q = np.radians(np.atleast_2d(np.asarray(q_path, dtype=float)))
    k = len(Q)
    if k == 0 or scene.empty:
        return LegCollision(True, math.inf)
    M = np.where(scene.is_self, options.self_margin_mm, obst_margin)
    tol = np.where(M > 0, np.minimum(options.tolerance_mm, np.maximum(M, 0.0)), options.tolerance_mm)
    # Exact below margin + lookahead for obstacle pairs; self pairs (mesh against mesh, ~100x
    # dearer) exactly only below their margin: above it their hull distance is the bound.
    upto = M + np.where(scene.is_self, 0.0, options.lookahead_mm)
    reach = scene.reach
    pa, pb = scene.pa, scene.pb
    span = max(k - 1, 1)
    checks = [0]
    exact_min = np.full(len(pa), np.inf)  # smallest exact distance seen, per pair
    exact_at = np.zeros(len(pa))

    def pair_delta(qa, qb):
        d = reach @ np.abs(qb - qa)
        return d[pa] + d[pb]

    def evaluate(q, w, need=None, prev=None, thr=upto):
        L, X = _evaluate(scene, robot, q, thr, need, prev)
        checks[0] += 1
        better = X & (L < exact_min)
        exact_min[better] = L[better]
        exact_at[better] = w
        return L, X

    def violation(L, X, where):
        bad = X & (L < M)
        j = int(np.flatnonzero(bad)[np.argmin((L - M)[bad])])
        d = float(L[j])
        other, body = scene.pair_names(j)
        what = ("self-collision" if scene.is_self[j] else "collision") if d <= 0 else \
            f"clearance {d:.1f} mm < margin {M[j]:g} mm"
        kind = "self" if scene.is_self[j] else ""
        return LegCollision(False, d, where,
                            (other, body), f"{what}: {body} vs {other} at {100 * where:.1f}% of the leg",
                            checks[0], d, d if kind else math.inf, where if kind else None,
                            (other, body) if kind else None)

    # -- safety pass: the continuous check against the margins. A point is (w, q, D, X): path
    # parameter, joints (rad), per-pair distance lower bounds, which of them are exact.
    D, X = evaluate(Q[0], 0.0)
    if (X & (D < M)).any():
        return violation(D, X, 0.0)
    a = (0.0, Q[0], D, X)
    leaves = []  # accepted pieces (point a, point b)
    for s in range(k - 1):
        # Pairs whose lower bound at the previous sample exceeds the whole step's motion bound by
        # the margin need no fresh distance: carry the (still proven) lower bound D_a - delta.
        w = (s + 1) / span
        carry = a[2] - pair_delta(a[1], Q[s + 1])
        need = carry < M
        if need.any():
            D, X = evaluate(Q[s + 1], w, need, carry)
            if (X & (D < M)).any():
                return violation(D, X, w)
        else:
            D, X = carry, np.zeros(len(pa), bool)
        b = (w, Q[s + 1], D, X)
        stack = [(a, b, 0)]
        while stack:
            pa_, pb_, depth = stack.pop()
            delta = pair_delta(pa_[1], pb_[1])
            lower = _interval_bound(pa_[2], pb_[2], delta)
            uncertain = lower < M - tol
            if not uncertain.any():
                leaves.append((pa_, pb_))
                continue
            wm = (pa_[0] + pb_[0]) / 2
            if depth >= options.max_depth:
                j = int(np.argmin(lower - M))
                return LegCollision(False, float(lower[j]), wm, scene.pair_names(j),
                                    "continuous check did not converge (bisection depth limit)",
                                    checks[0], float(lower[j]))
            qm = (pa_[1] + pb_[1]) / 2
            Dm, Xm = evaluate(qm, wm, uncertain, np.maximum(pa_[2], pb_[2]) - delta / 2)
            if (Xm & (Dm < M)).any():
                return violation(Dm, Xm, wm)
            m = (wm, qm, Dm, Xm)
            stack.append((m, pb_, depth + 1))
            stack.append((pa_, m, depth + 1))
        a = b
    if k == 1:
        leaves.append((a, a))

    # -- report pass: tighten the bound of each class (obstacles, self) to the exact minimum
    def bound(p0, p1, mask):
        return float(np.min(np.where(mask, _interval_bound(p0[2], p1[2], pair_delta(p0[1], p1[1])), np.inf)))

    settled: dict = {}  # w -> the point as settled last (pieces share their ends)

    def settle(p, mask, E, gap):
        """The point with its loose bounds (not exact, below E - gap) replaced by distances
        that are exact below E (or a bound >= E)."""
        p = settled.get(p[0], p)
        need = mask & ~p[3] & (p[2] < E - gap)
        if not need.any():
            return p
        thr = np.where(need, E, np.inf)
        D, X = evaluate(p[1], p[0], need, p[2], thr)
        p = (p[0], p[1], D, p[3] | X | (need & (D >= E - gap)))
        settled[p[0]] = p
        return p

    def report(mask: np.ndarray, tighten: bool = True):
        if not mask.any():
            return math.inf, None, None
        gap = options.report_gap_mm
        lows = [bound(p0, p1, mask) for p0, p1 in leaves]
        i0 = int(np.argmin(lows))
        p0, p1 = leaves[i0]
        Lb = np.where(mask, _interval_bound(p0[2], p1[2], pair_delta(p0[1], p1[1])), np.inf)
        j = int(np.argmin(Lb))
        if not tighten:  # the proven bound of the safety pass as it stands
            return lows[i0], (p0[0] + p1[0]) / 2, scene.pair_names(j)
        E = float(np.min(np.where(mask, exact_min, np.inf)))
        if not math.isfinite(E):  # nothing exact yet: the closest pair where it is closest
            one = np.zeros(len(pa), bool)
            one[j] = True
            p = p0 if p0[2][j] <= p1[2][j] else p1
            evaluate(p[1], p[0], one, None, np.full(len(pa), np.inf))
            E = float(np.min(np.where(mask, exact_min, np.inf)))
        heap = [(v, i, p0, p1, 0) for i, (v, (p0, p1)) in enumerate(zip(lows, leaves))]
        heapq.heapify(heap)
        final = math.inf
        counter = len(heap)
        while heap:
            v, _, p0, p1, depth = heapq.heappop(heap)
            if v >= E - gap:  # the heap's smallest: every other piece is at least as clear
                final = min(final, v)
                break
            if depth >= options.max_depth:  # a safety net: keep its (valid) bound
                final = min(final, v)
                continue
            # first make the ends' bounds exact where they matter, then bisect if still loose
            q0_, q1_ = settle(p0, mask, E, gap), settle(p1, mask, E, gap)
            E = float(np.min(np.where(mask, exact_min, np.inf)))
            v = bound(q0_, q1_, mask)
            if v < E - gap:
                delta = pair_delta(q0_[1], q1_[1])
                lb = np.where(mask, _interval_bound(q0_[2], q1_[2], delta), np.inf)
                need = lb < E - gap
                qm, wm = (q0_[1] + q1_[1]) / 2, (q0_[0] + q1_[0]) / 2
                Dm, Xm = evaluate(qm, wm, need, np.maximum(q0_[2], q1_[2]) - delta / 2,
                                  np.where(need, E, np.inf))
                E = float(np.min(np.where(mask, exact_min, np.inf)))
                m = (wm, qm, Dm, Xm | (need & (Dm >= E - gap)))
                children = ((q0_, m), (m, q1_))
            else:
                children = ((q0_, q1_),)
            for c0, c1 in children:
                counter += 1
                heapq.heappush(heap, (bound(c0, c1, mask), counter, c0, c1, depth + 1))
        value = min(final, E)
        j = int(np.argmin(np.where(mask, exact_min, np.inf)))
        return value, float(exact_at[j]), scene.pair_names(j)

    d_o, w_o, which_o = report(~scene.is_self)
    d_s, w_s, which_s = report(scene.is_self, tighten=False)
    return LegCollision(True, d_o, w_o, which_o, "", checks[0], d_o, d_s, w_s, which_s)
