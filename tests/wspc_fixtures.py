"""Small cells and a fake robot model for the controller, checker and CLI tests."""
import numpy as np

from planner.model.workspace import LinkPoint, Workspace, WorkspaceSet


def lp(kind, ws, x, y, z):
    return LinkPoint(kind, ws, (float(x), float(y), float(z)))


def spec_set() -> WorkspaceSet:
    """The spec's first figure: ws1 exactly as the spec, ws2 and ws3 axis-aligned beside it.

    Paths (world): 1->2 (450,50,0)->(450,150,0); 2->3 (550,250,0)->(650,50,0);
    3->1 (650,-50,0)->(450,-50,0); 3->2 (700,50,0)->(550,150,0).
    """
    ws1 = Workspace(1, (450, -50, -50, 0, 0, 0), (100, 100, 100), 5,
                    (lp("entry", 3, 0, 0, 50),), (lp("exit", 2, 0, 100, 50),), "ToolCenter_pos")
    ws2 = Workspace(2, (450, 150, -50, 0, 0, 0), (100, 100, 100), 5,
                    (lp("entry", 3, 100, 0, 50), lp("entry", 1, 0, 0, 50)),
                    (lp("exit", 3, 100, 100, 50),))
    ws3 = Workspace(3, (650, -50, -50, 0, 0, 0), (100, 100, 100), 5,
                    (lp("entry", 2, 0, 100, 50),),
                    (lp("exit", 1, 0, 0, 50), lp("exit", 2, 50, 100, 50)))
    return WorkspaceSet((ws1, ws2, ws3))


SPEC_XML = """<workspace_set>
  <workspace number="1" name="ToolCenter_pos">
    <origin x="450" y="-50" z="-50" yaw="0" pitch="0" roll="0"/>
    <dimensions x="100" y="100" z="100"/>
    <entry_points><point ws_num="3" x="0" y="0" z="50"/></entry_points>
    <exit_points><point ws_num="2" x="0" y="100" z="50"/></exit_points>
    <tolerance radius="5"/>
  </workspace>
  <workspace number="2">
    <origin x="450" y="150" z="-50"/>
    <dimensions x="100" y="100" z="100"/>
    <entry_points><point ws_num="3" x="100" y="0" z="50"/><point ws_num="1" x="0" y="0" z="50"/></entry_points>
    <exit_points><point ws_num="3" x="100" y="100" z="50"/></exit_points>
    <tolerance radius="5"/>
  </workspace>
  <workspace number="3">
    <origin x="650" y="-50" z="-50"/>
    <dimensions x="100" y="100" z="100"/>
    <entry_points><point ws_num="2" x="0" y="100" z="50"/></entry_points>
    <exit_points><point ws_num="1" x="0" y="0" z="50"/><point ws_num="2" x="50" y="100" z="50"/></exit_points>
    <tolerance radius="5"/>
  </workspace>
</workspace_set>
"""

#: The four paths of the spec's first figure, (src, dst, exit world, entry world).
PATHS = {(1, 2): ((450, 50, 0), (450, 150, 0)), (2, 3): ((550, 250, 0), (650, 50, 0)),
         (3, 1): ((650, -50, 0), (450, -50, 0)), (3, 2): ((700, 50, 0), (550, 150, 0))}
CENTRES = {1: (500, 0, 0), 2: (500, 200, 0), 3: (700, 0, 0)}


def pose(x, y, z, yaw=0.0, pitch=0.0, roll=0.0):
    return np.array([x, y, z, yaw, pitch, roll], dtype=float)


def intersecting_set() -> WorkspaceSet:
    """The third figure: two boxes that overlap (no paths), and a third far away."""
    a = Workspace(1, (0, 0, 0, 0, 0, 0), (100, 100, 100), 5)
    b = Workspace(2, (60, 60, 0, 30, 0, 0), (120, 60, 100), 5)
    return WorkspaceSet((a, b))


def crossing_set() -> WorkspaceSet:
    """The second figure: the path 1 -> 2 runs straight through workspace 3."""
    ws1 = Workspace(1, (0, 0, 0, 0, 0, 0), (100, 100, 100), 5, (), (lp("exit", 2, 100, 50, 50),))
    ws2 = Workspace(2, (400, 0, 0, 0, 0, 0), (100, 100, 100), 5, (lp("entry", 1, 0, 50, 50),), ())
    ws3 = Workspace(3, (200, 0, 0, 0, 0, 0), (100, 100, 100), 5)
    return WorkspaceSet((ws1, ws2, ws3))


class FakeArm:
    """A 2-joint revolute arm (6 joint values, only A1 and A2 move the TCP):
    TCP = centre + Rz(q1) Ry(q2) (length, 0, 0). Orientation reported as zeros."""

    def __init__(self, centre, length):
        self.c = np.asarray(centre, dtype=float)
        self.L = float(length)

    def tcp_positions(self, Q):
        Q = np.radians(np.atleast_2d(np.asarray(Q, dtype=float)))
        q1, q2 = Q[:, 0], Q[:, 1]
        v = np.stack([np.cos(q1) * np.cos(q2), np.sin(q1) * np.cos(q2), -np.sin(q2)], axis=1)
        return self.c + self.L * v

    def tcp_pose(self, q):
        return np.concatenate([self.tcp_positions(q)[0], np.zeros(3)])
