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


@pytest.mark.parametrize("rotated", [False, True])
def test_intersecting_pairs_equal_brute_force_on_random_sets_with_touching_faces(rotated):
    """Set scale (issue 17): the broad phase + A-frame SAT give exactly the all-pairs
    world-frame SAT's pairs, on generated sets (axis-aligned and rotated) with touching
    neighbours added in their frames."""
    from planner.model import geometry as geo
    from planner.model.random_sets import random_workspace_set

    rng = np.random.default_rng(40 + rotated)
    base = random_workspace_set(rng, 150, rotated=rotated, axis_aligned=not rotated,
                                intersect_prob=0.4, spacing_mm=150.0)
    ws = list(base.workspaces)
    for k in range(60):  # a touching neighbour: the same frame, shifted by one dimension
        w = ws[int(rng.integers(0, 150))]
        ax = int(rng.integers(0, 3))
        shift = np.zeros(3)
        shift[ax] = w.dimensions[ax]
        corner = base.to_world(w.number, shift)
        ws.append(Workspace(151 + k, tuple(float(x) for x in corner) + w.origin[3:],
                            tuple(float(x) for x in rng.uniform(10, 100, 3).round(3)), 1))
    s = WorkspaceSet(tuple(ws))
    m = len(s)
    ia, ib = np.triu_indices(m, 1)
    hit = geo._boxes_intersect_world(s.origins[ia], s.rotations[ia], s.dims[ia],
                                     s.origins[ib], s.rotations[ib], s.dims[ib])
    want = tuple(sorted((s.numbers[a], s.numbers[b]) for a, b in zip(ia[hit], ib[hit])))
    assert s.intersecting_pairs == want
    assert len(want) > 60


def test_links_world_points_equal_to_world_bit_for_bit():
    """The batched link computation gives the per-point ``to_world`` numbers exactly, and
    ``link`` finds every link."""
    from planner.model.random_sets import random_workspace_set

    s = random_workspace_set(np.random.default_rng(8), 300, link_prob=0.6)
    assert len(s.links) > 300
    assert [(k.src, k.dst) for k in s.links] == sorted((k.src, k.dst) for k in s.links)
    for k in s.links:
        assert np.array_equal(k.exit_world, s.to_world(k.src, s[k.src].exit_to(k.dst).local))
        assert np.array_equal(k.entry_world, s.to_world(k.dst, s[k.dst].entry_from(k.src).local))
        assert s.link(k.src, k.dst) is k
    assert s.link(1, 1) is None
