"""An independent mesh oracle for the robot checks: the URDF's own collision meshes read here
with trimesh and placed by Pinocchio's own ``updateGeometryPlacements`` (not the product's
placement code, not its FCL objects), distances by ``trimesh.proximity`` closest points.

Obstacles are spheres (the exact distance from a mesh to a sphere is the closest-point distance
from its centre minus the radius) or boxes (collision only, via trimesh's CollisionManager).
Self distances: link mesh against link mesh by trimesh's CollisionManager (``min_distance_other``,
one manager per link, moved by Pinocchio's placements), for the link pairs a test names.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import trimesh

from planner.robot.kinematics import example_robot_data_dir, ur5_urdf_path


class MeshOracle:
    """``urdf``: path (None: the UR5); ``base_xyz_yaw``: (x, y, z mm, yaw deg) of the base;
    ``locked``: {joint name: rad} held fixed; ``tools``: [(name, frame name, (4, 4) placement
    in that frame mm, trimesh mm)] tool shapes, for the self distances (named as the product
    names its tool parts, ``tool:<name>``)."""

    def __init__(self, urdf=None, base_xyz_yaw=(0.0, 0.0, 0.0, 0.0), locked=None, tools=()):
        path = str(urdf or ur5_urdf_path())
        model = pin.buildModelFromUrdf(path)
        geom = pin.buildGeomFromUrdf(model, path, pin.GeometryType.COLLISION,
                                     package_dirs=[str(example_robot_data_dir())])
        if locked:
            q_ref = pin.neutral(model)
            ids = []
            for name, v in locked.items():
                jid = model.getJointId(name)
                q_ref[model.joints[jid].idx_q] = v
                ids.append(jid)
            model, geom = pin.buildReducedModel(model, geom, ids, q_ref)
        self.model, self.geom = model, geom
        self.data, self.gdata = model.createData(), geom.createData()
        x, y, z, yaw = base_xyz_yaw
        self.base = pin.SE3(pin.utils.rpyToMatrix(0, 0, np.radians(yaw)), np.array([x, y, z]) / 1000)
        self._managers = {}
        self.meshes = []
        #: the URDF link each collision mesh belongs to (the names the product's pairs use)
        self.links = [model.frames[g.parentFrame].name for g in geom.geometryObjects]
        for g in geom.geometryObjects:
            if g.meshPath.lower().endswith((".stl", ".dae", ".obj")):
                m = trimesh.load(g.meshPath, force="mesh")
                m.apply_scale(np.asarray(g.meshScale) * 1000)
            else:  # a box primitive (e.g. the UR's ee_link)
                m = trimesh.creation.box(extents=2000 * np.asarray(g.geometry.halfSide))
            self.meshes.append((g.parentJoint, m))
        self.tools = [(name, model.getFrameId(frame), np.asarray(T, float), m) for name, frame, T, m in tools]

    def placed(self, q_deg, moving_only=True):
        """[(joint, trimesh in the world, mm)] at q (degrees)."""
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, np.radians(q_deg))
        out = []
        for (joint, m), M in zip(self.meshes, self.gdata.oMg):
            if moving_only and joint == 0:
                continue
            W = self.base * M
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = W.rotation, W.translation * 1000
            out.append((joint, m.copy().apply_transform(T)))
        return out

    def _transforms(self, q_deg):
        """[(joint, mesh in its own frame, world <- mesh (4, 4) mm)] at q (degrees)."""
        pin.updateGeometryPlacements(self.model, self.data, self.geom, self.gdata, np.radians(q_deg))
        out = []
        for (joint, m), M in zip(self.meshes, self.gdata.oMg):
            W = self.base * M
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = W.rotation, W.translation * 1000
            out.append((joint, m, T))
        return out

    def _tool_transforms(self):
        """[(name, world <- tool shape (4, 4) mm)] at the configuration of the last placement."""
        out = []
        for name, fid, T_shape, _ in self.tools:
            W = self.base * pin.updateFramePlacement(self.model, self.data, fid)
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = W.rotation, W.translation * 1000
            out.append((name, T @ T_shape))
        return out

    def sphere_distance(self, q_deg, centre, radius) -> float:
        """Smallest distance (mm) from any moving link mesh to a sphere; 0 on contact. The
        sphere's centre is taken into each mesh's own frame (distances are invariant under the
        rigid placement), so the meshes are not copied per configuration."""
        best = np.inf
        for joint, m, T in self._transforms(q_deg):
            if joint == 0:
                continue
            c = (np.asarray(centre, float) - T[:3, 3]) @ T[:3, :3]  # R^T (c - t)
            _, d, _ = trimesh.proximity.closest_point(m, c[None])
            inside = m.is_watertight and m.contains(c[None])[0]
            best = min(best, 0.0 if inside else max(float(d[0]) - radius, 0.0))
        return best

    def collides_with_boxes(self, q_deg, boxes) -> bool:
        """Any moving link mesh in contact with any box ((sx, sy, sz), centre (3,)) — axis-aligned.
        Two trimesh collision managers: the boxes (built once per set of boxes) and the link
        meshes (built once, moved to each configuration by their transforms)."""
        key = tuple((tuple(map(float, s)), tuple(map(float, c))) for s, c in boxes)
        cm = self._managers.get(key)
        if cm is None:
            cm = self._managers[key] = trimesh.collision.CollisionManager()
            for i, (size, centre) in enumerate(boxes):
                T = np.eye(4)
                T[:3, 3] = centre
                cm.add_object(f"b{i}", trimesh.creation.box(extents=size), T)
        links = self._managers.get("links")
        if links is None:
            links = self._managers["links"] = trimesh.collision.CollisionManager()
            for i, (joint, m) in enumerate(self.meshes):
                if joint != 0:
                    links.add_object(f"l{i}", m)
        for i, (joint, _, T) in enumerate(self._transforms(q_deg)):
            if joint != 0:
                links.set_transform(f"l{i}", T)
        return links.in_collision_other(cm)

    def self_contact(self, q_deg, skip_pairs=()) -> bool:
        """Two links in contact, other than ones on the same or adjacent joints and ``skip_pairs``
        (joint index pairs)."""
        parts = self.placed(q_deg, moving_only=False)
        parents = list(self.model.parents)
        for i, (ja, a) in enumerate(parts):
            for jb, b in parts[:i]:
                if ja == jb or parents[ja] == jb or parents[jb] == ja or (ja, jb) in skip_pairs \
                        or (jb, ja) in skip_pairs:
                    continue
                cm = trimesh.collision.CollisionManager()
                cm.add_object("a", a)
                if cm.in_collision_single(b):
                    return True
        return False

    def self_distances(self, q_deg, pairs) -> dict:
        """{(link a, link b): distance mm} of the named pairs (links or tools) at q (degrees):
        the smallest distance between the two collision meshes (0 on contact)."""
        per = self._managers.get("per_link")
        if per is None:
            per = self._managers["per_link"] = {}
            for i, (link, (_, m)) in enumerate(zip(self.links, self.meshes)):
                cm = per.setdefault(link, trimesh.collision.CollisionManager())
                cm.add_object(f"m{i}", m)
            for name, _, _, m in self.tools:
                per.setdefault(name, trimesh.collision.CollisionManager()).add_object(name, m)
        for i, (link, (_, _, T)) in enumerate(zip(self.links, self._transforms(q_deg))):
            per[link].set_transform(f"m{i}", T)
        for name, T in self._tool_transforms():
            per[name].set_transform(name, T)
        return {(a, b): max(float(per[a].min_distance_other(per[b])), 0.0) for a, b in pairs}

    def min_self_distance(self, q_deg, pairs, upto=np.inf):
        """``(distance mm, pair)``: the smallest mesh distance over the named link pairs at q
        (degrees), or ``(upto, None)`` when none is below ``upto``. Pairs whose bounding balls
        (each mesh's own, placed by Pinocchio) are ``upto`` apart are not measured: a dense
        sample of a move costs only its near pairs."""
        balls = self._managers.get("balls")
        if balls is None:
            balls = self._managers["balls"] = {}
            for link, (_, m) in zip(self.links, self.meshes):
                c = (m.vertices.min(axis=0) + m.vertices.max(axis=0)) / 2
                balls.setdefault(link, []).append((c, float(np.linalg.norm(m.vertices - c, axis=1).max())))
            for name, _, _, m in self.tools:
                c = (m.vertices.min(axis=0) + m.vertices.max(axis=0)) / 2
                balls[name] = [(c, float(np.linalg.norm(m.vertices - c, axis=1).max()))]
        placed = {}
        for link, (_, _, T) in zip(self.links, self._transforms(q_deg)):
            placed.setdefault(link, []).append(T)
        for name, T in self._tool_transforms():
            placed[name] = [T]
        world = {link: [(T[:3, :3] @ c + T[:3, 3], r) for (c, r), T in zip(balls[link], placed[link])]
                 for link in balls}
        near = [(a, b) for a, b in pairs
                if min(np.linalg.norm(ca - cb) - ra - rb for ca, ra in world[a] for cb, rb in world[b]) < upto]
        best, which = upto, None
        for pair, d in self.self_distances(q_deg, near).items():
            if d < best:
                best, which = d, pair
        return best, which
