"""workspace: the frozen model's lookups and geometry on the spec's example."""
from pathlib import Path

import numpy as np
import pytest

from planner.rules.validation import parse_xml
from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.fixture(scope="module")
def spec():
    return parse_xml(CONFIGS / "spec_example.xml")


def test_lookup_by_number(spec):
    assert spec.numbers == (1, 2, 3)
    assert spec[2].name == "Left_station"
    assert 3 in spec and 4 not in spec
    with pytest.raises(KeyError, match="no workspace 4"):
        spec[4]


def test_the_spec_paths_and_only_those(spec):
    assert [(k.src, k.dst) for k in spec.links] == [(1, 2), (2, 3), (3, 1), (3, 2)]
    # 1.Ex1 -> 2.En2: the world points of those very list entries
    k = spec.link(1, 2)
    assert np.allclose(k.exit_world, spec.to_world(1, spec[1].exit_points[0].local))
    assert np.allclose(k.entry_world, spec.to_world(2, spec[2].entry_points[1].local))
    assert np.allclose(spec.link(3, 2).exit_world, spec.to_world(3, spec[3].exit_points[1].local))
    assert spec.link(2, 1) is None
    assert k.length == pytest.approx(np.linalg.norm(k.entry_world - k.exit_world))


def test_workspace_1_is_the_spec_box(spec):
    w = spec[1]
    assert w.origin == (450, -50, -50, 0, 0, 0) and w.dimensions == (100, 100, 100)
    assert np.allclose(spec.centre(1), [500, 0, 0])
    assert np.allclose(spec.to_world(1, (0, 0, 50)), [450, -50, 0])


def test_contains_and_containing(spec):
    assert spec.containing(spec.centre(2)) == (2,)
    assert spec.containing([0, 0, 0]) == ()
    inside = spec.contains(np.array([spec.centre(n) for n in spec.numbers]))
    assert np.array_equal(inside, np.eye(3, dtype=bool))
    # the surface counts, within surface_eps
    assert spec.containing([450 - 5e-5, 0, 0]) == (1,)
    assert spec.containing([450 - 1e-3, 0, 0]) == ()


def test_at_point_is_the_half_sphere(spec):
    p = spec[1].entry_points[0]  # world (450, -50, 0), on an edge of box 1
    assert spec.at_point([452, -48, 0], 1, p)       # inside the box, within 5 mm
    assert not spec.at_point([448, -48, 0], 1, p)   # within 5 mm but outside the box
    assert not spec.at_point([456, -44, 0], 1, p)   # inside the box, too far


def test_world_local_round_trip(spec):
    p = np.array([[400.0, 300.0, 10.0], [1.0, 2.0, 3.0]])
    assert np.allclose(spec.to_world(2, spec.to_local(2, p)), p)


def test_intersecting_pairs():
    a = Workspace(1, (0, 0, 0, 0, 0, 0), (10, 10, 10), 1)
    b = Workspace(2, (5, 5, 5, 45, 0, 0), (10, 10, 10), 1)
    c = Workspace(5, (100, 0, 0, 0, 0, 0), (10, 10, 10), 1)
    d = Workspace(3, (10, 0, 0, 0, 0, 0), (10, 10, 10), 1)  # touches a's face
    s = WorkspaceSet((c, a, b, d))
    assert s.intersecting_pairs == ((1, 2), (1, 3), (2, 3))


def test_frozen_and_equality_ignores_lines():
    p = LinkPoint("exit", 2, (0.0, 1.0, 2.0), line=4)
    assert p == LinkPoint("exit", 2, (0.0, 1.0, 2.0), line=99)
    w = Workspace(1, (0, 0, 0, 0, 0, 0), (1, 1, 1), 1, exit_points=(p,))
    with pytest.raises(Exception):
        w.number = 2
    assert w.exit_to(2) is p and w.entry_from(2) is None


def test_with_workspace_replaces_or_adds(spec):
    w = spec[2]
    moved = Workspace(2, (0, 0, 0, 0, 0, 0), w.dimensions, w.tolerance, w.entry_points,
                      w.exit_points, w.name)
    s2 = spec.with_workspace(moved)
    assert s2[2].origin == (0, 0, 0, 0, 0, 0) and s2.numbers == (1, 2, 3)
    assert spec[2].origin != s2[2].origin  # the original is untouched
    s3 = spec.with_workspace(Workspace(9, (0, 0, 0, 0, 0, 0), (1, 1, 1), 1))
    assert s3.numbers == (1, 2, 3, 9)


def test_empty_set_arrays():
    s = WorkspaceSet(())
    assert s.origins.shape == (0, 3) and s.rotations.shape == (0, 3, 3)
    assert s.intersecting_pairs == () and s.links == ()


def test_intersecting_pairs_equal_all_pairs_sat_on_random_sets():
    from planner.model import geometry as geo

    rng = np.random.default_rng(11)
    for _ in range(20):
        m = int(rng.integers(2, 30))
        ws = tuple(Workspace(n + 1, tuple(rng.uniform(-300, 300, 3)) + tuple(rng.uniform(-180, 180, 3)),
                             tuple(rng.uniform(10, 200, 3)), 1) for n in range(m))
        s = WorkspaceSet(ws)
        ia, ib = np.triu_indices(m, 1)
        hit = geo.boxes_intersect(s.origins[ia], s.rotations[ia], s.dims[ia],
                                  s.origins[ib], s.rotations[ib], s.dims[ib])
        assert s.intersecting_pairs == tuple((int(a) + 1, int(b) + 1) for a, b in zip(ia[hit], ib[hit]))
