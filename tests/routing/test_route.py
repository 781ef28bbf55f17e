"""``make_move`` / ``make_route`` (the router's constructors without the frozen dataclass's
``__init__``) build the same instances as ``Move(...)`` / ``Route(...)``."""
import dataclasses
import pickle

import pytest

from planner.routing.route import Move, Route, make_move, make_route


def test_make_move_and_route_are_the_dataclasses():
    a = (1.0, 2.0, 3.0, 0.0, -0.0, 90.0)
    b = (4.0, 6.0, 3.0, 0.0, 0.0, 90.0)
    m = make_move("crossing", (1, 2), a, b)
    ref = Move("crossing", (1, 2), a, b)
    assert m == ref and hash(m) == hash(ref) and repr(m) == repr(ref)
    assert m.length == ref.length == 5.0 and m.to_json() == ref.to_json()
    assert pickle.loads(pickle.dumps(m)) == ref
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.kind = "inside"
    fields = dict(moves=(m,), workspaces=(1, 2), length_mm=5.0, robot_name="R", start=a,
                  goal=b, refined=True, graph_length_mm=5.5, notes=("n",), path_nodes=("start", "goal"))
    r, want = make_route(**fields), Route(**fields)
    assert r == want and repr(r) == repr(want) and r.to_json() == want.to_json()
    assert r.path_nodes == want.path_nodes and dataclasses.replace(r, notes=()).notes == ()
    assert set(vars(r)) == {f.name for f in dataclasses.fields(Route)}
    assert set(vars(m)) == {f.name for f in dataclasses.fields(Move)}
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.length_mm = 1.0
