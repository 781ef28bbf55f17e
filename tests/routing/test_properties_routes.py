"""The hard rule, checked on random cells (issue 8): no route, no program that the controller
refuses.

On cells from tests/strategies.py (thin boxes, touching faces, intersecting pairs, exit/entry
points on faces, edges and corners, random numbering, both Euler conventions):

* every move of every route ``plan_route`` returns is legal by the independent dense-sampling
  oracle (tests/oracle.py) — "no route is returned that the oracle finds illegal" — and the
  moves join start to goal;
* the program ``emit_program`` writes for it is accepted by the program checker;
* a start and goal in one workspace always get a route (the straight move is legal);
* the exact legality check (``straight_verdicts``) and the checker agree with the oracle on
  random segments, including transfers near exit/entry points of random links. Boundary ties
  (the oracle cannot decide within 1e-3 mm) are reported with ``hypothesis.event``, not
  guessed. (test_legality.py covers linkless random cells and one fixed transfer geometry; this
  file adds random links and the checker.)
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import event, given, note, settings
from hypothesis import strategies as st

from oracle import oracle_straight_legal
from planner.rules.checker import check_program
from planner.model.errors import CODES, WspcError
from planner.rules.legality import straight_verdicts
from planner.routing.program import emit_program
from planner.routing.router import NoRoute, RouteOptions, plan_route
from strategies import angles, cells

ROUND = 0.5e-3 * math.sqrt(3.0)  # the program writes 3 decimals


def _inside(draw, cell, k, lo=0.02, hi=0.98):
    """A world pose strictly inside workspace at position k (oracle's own frame)."""
    boxes, _ = cell.oracle_data()
    b = boxes[k]
    frac = np.array([draw(st.floats(lo, hi)) for _ in range(3)])
    p = b.world(frac * b.d)
    return np.r_[p, [draw(angles) for _ in range(3)]]


def _oracle_verdict(boxes, olinks, p0, p1):
    v = oracle_straight_legal(boxes, olinks, p0, p1)
    if v == "boundary":
        event("oracle tie (boundary)")
    return v


@given(cell=cells(max_size=6), data=st.data(),
       orientation=st.sampled_from(["interpolate", "keep"]))
def test_every_route_is_legal_by_the_oracle_and_its_program_is_accepted(cell, data, orientation):
    m = len(cell.wset)
    ks = data.draw(st.integers(0, m - 1), label="start box")
    kg = data.draw(st.integers(0, m - 1), label="goal box")
    start = _inside(data.draw, cell, ks)
    goal = _inside(data.draw, cell, kg)
    options = RouteOptions(orientation=orientation, k=data.draw(st.sampled_from([1, 3])))
    try:
        route = plan_route(cell.wset, start, goal, options)
    except NoRoute as exc:
        # Only allowed when start and goal share no workspace (else one straight move does).
        common = set(cell.wset.containing(start[:3])) & set(cell.wset.containing(goal[:3]))
        assert not common, f"no route although both are in workspace(s) {common}: {exc.reason}"
        event("no route")
        return
    except WspcError as err:
        # Rounding the goal to 3 decimals may push it out of a thin box: E502, never a crash.
        assert err.code in CODES and err.code == 502, str(err)
        event("goal rounded outside")
        return
    event(f"route with {len(route.moves)} moves, kinds "
          f"{sorted({mv.kind for mv in route.moves})}")
    boxes, olinks = cell.oracle_data()
    # The moves join up: start -> ... -> goal.
    if route.moves:
        assert np.allclose(route.moves[0].start[:3], start[:3], atol=ROUND)
        assert np.allclose(route.moves[-1].end[:3], goal[:3], atol=ROUND)
        for a, b in zip(route.moves, route.moves[1:]):
            assert a.end == b.start
    for mv in route.moves:
        v = _oracle_verdict(boxes, olinks, mv.start, mv.end)
        note(f"{mv.kind} {mv.workspaces}: {mv.start[:3]} -> {mv.end[:3]}: oracle {v}")
        assert v is not False, f"the oracle refuses a routed {mv.kind} move {mv.workspaces}"
    text = emit_program(route, robot_name="ROBOT", cell_name="random")
    r = check_program(cell.wset, text, start_pose=route.start)
    assert r.legal, r.summary()
    assert r.motions_checked == len(route.moves)


#: a box-relative coordinate away from the box's faces (inside, or outside by >= 2 %)
_frac = st.floats(0.02, 0.98) | st.floats(1.02, 2.5) | st.floats(-1.5, -0.02)


@st.composite
def _segment_ends(draw, cell):
    """Segment ends, each placed relative to some box and away from its faces (a segment lying
    in a face plane is a tie the oracle can only refine slowly): inside a box, outside near
    one, or near an exit/entry point (in or out of its tolerance half-sphere)."""
    boxes, olinks = cell.oracle_data()
    if olinks and draw(st.booleans()):
        ebox, ex, er, nbox, en, nr = olinks[draw(st.integers(0, len(olinks) - 1))]
        j0 = np.array([draw(st.floats(-1.5, 1.5)) for _ in range(3)]) * er
        j1 = np.array([draw(st.floats(-1.5, 1.5)) for _ in range(3)]) * nr
        event("segment near a link")
        return ex + j0, en + j1
    k0, k1 = (draw(st.integers(0, len(boxes) - 1)) for _ in range(2))
    f0, f1 = (np.array([draw(_frac) for _ in range(3)]) for _ in range(2))
    return boxes[k0].world(f0 * boxes[k0].d), boxes[k1].world(f1 * boxes[k1].d)


@settings(max_examples=100)
@given(cell=cells(max_size=5), data=st.data())
def test_exact_check_and_checker_agree_with_the_oracle_on_linked_cells(cell, data):
    boxes, olinks = cell.oracle_data()
    segs = [data.draw(_segment_ends(cell)) for _ in range(8)]
    P0 = np.array([s[0] for s in segs])
    P1 = np.array([s[1] for s in segs])
    exact = straight_verdicts(cell.wset, P0, P1).legal
    oracle = [_oracle_verdict(boxes, olinks, a, b) for a, b in zip(P0, P1)]
    for k, o in enumerate(oracle):
        if o != "boundary":
            assert bool(exact[k]) == o, (k, P0[k], P1[k], bool(exact[k]), o)
            event(f"agree: {'legal' if o else 'refused'}")
    # The checker replays the same moves as a program and refuses the first one the oracle
    # refuses (unless a tie comes first: then it is not judged).
    lines = ["Moves ROBOT #{" + ", ".join(repr(float(v)) for v in p) + ", 0, 0, 0}" for p in P1]
    text = "\n".join(lines) + "\n"
    # A program is a chain: move k starts where move k-1 ended.
    chain0 = np.vstack([P0[:1], P1[:-1]])
    chain_oracle = [_oracle_verdict(boxes, olinks, a, b) for a, b in zip(chain0, P1)]
    r = check_program(cell.wset, text, start_pose=np.r_[P0[0], 0, 0, 0])
    first_false = next((k for k, o in enumerate(chain_oracle) if o is False), None)
    first_tie = next((k for k, o in enumerate(chain_oracle) if o == "boundary"), None)
    if first_tie is not None and (first_false is None or first_tie < first_false):
        return
    if first_false is None:
        assert r.legal, r.summary()
    else:
        assert not r.legal and r.first_refused.line == first_false + 1, r.summary()
