"""What else stands in the cell: the plan's obstacles and the camera's clutter as coal shapes.

An :class:`Obstacle` is a static shape in the world (the robot base frame): a ``box``
(``coal.Box``), a ``cylinder`` (``coal.Cylinder``, its axis along its own z), a ``mesh``
(a ``coal.BVHModelOBBRSS`` of the file's triangles, read with open3d: STL, OBJ, PLY; its
surface, so a bin can be reached into) or a ``hull`` (``coal.Convex``, the convex hull of a
camera cluster's points and of their footprint on the table: the cluster "from the table
up", since the camera sees only its top and one side) or an ``octree`` (``coal.OcTree`` of
``coal.makeOctree``: the camera's stray points, those above the table that no cluster took,
in occupied cells of :data:`perception.scene.STRAY_CELL`, as octomap keeps a depth camera's
view).

:func:`plan_obstacles` builds those of ``environment.obstacles`` (:class:`plan.ObstacleSpec`),
:func:`cluster_obstacles` those of a raw scene's other clusters (``object.clutter:
obstacles``) and :func:`stray_obstacle` the one of its stray points. Every check of the later stages takes them as they are here.

:meth:`Obstacle.contains` tells which world points lie inside (box, cylinder, hull; a
mesh is a surface: none): a point of the hand or of the object inside an obstacle is a
collision for certain, the cheap test of the reach screen and of the object's own motion.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import coal
import numpy as np

from ..exceptions import PlanError
from ..plan.plan_types import matrix_to_rpy

logger = logging.getLogger(__name__)

__all__ = ["OBSTACLE_KINDS", "Obstacle", "cluster_obstacles", "obstacle_entry", "plan_obstacles",
           "read_mesh", "stray_obstacle"]

OBSTACLE_KINDS = ("box", "cylinder", "mesh", "hull", "octree")
HULL_MIN_POINTS = 4
STANDING_GAP = 0.02
"""A camera cluster whose lowest point is this close (m) to the table stands on it (the camera
cannot see its foot; its hull is made from the table up)."""


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A static obstacle.

    Attributes:
        index: Its index in the run's obstacles (plan's first, then the clusters').
        kind: One of :data:`OBSTACLE_KINDS`.
        oMo: (4,4) placement of its frame in the world (box/cylinder: the centre; mesh: the
            file's origin; hull: identity rotation at the points' centroid).
        size: box (x, y, z) extents; cylinder (radius, height); mesh and hull: the extents
            of the axis-aligned box of its vertices in its own frame (m).
        source: ``plan environment.obstacles[i]`` or ``camera cluster k``.
        geometry: The coal shape, in its own frame.
        vertices: (V,3) vertices in its own frame (box corners, mesh vertices, hull points;
            for a cylinder none: a (0,3) array).
        faces: (F,3) triangles of a mesh or hull (drawing), else None.
        mesh: The mesh file (kind mesh), else None; ``scale`` its scale.
        cells: (K,4) occupied boxes of an octree in its own frame (centre x, y, z, side), else
            None.
    """

    index: int
    kind: str
    oMo: np.ndarray
    size: tuple[float, ...]
    source: str
    geometry: coal.CollisionGeometry
    vertices: np.ndarray
    faces: np.ndarray | None = None
    mesh: str | None = None
    scale: float = 1.0
    cells: np.ndarray | None = None

    @property
    def centre(self) -> np.ndarray:
        """The world position of its frame (m)."""
        return self.oMo[:3, 3]

    @property
    def radius(self) -> float:
        """A bound of the distance from :attr:`centre` to any of its points (m)."""
        if self.kind == "cylinder":
            r, h = self.size
            return float(np.hypot(r, 0.5 * h))
        return float(np.linalg.norm(self.vertices, axis=1).max()) if len(self.vertices) else 0.0

    @property
    def name(self) -> str:
        """``obstacle 1 (box at [0.62, 0.20, 0.10])``."""
        c = ", ".join(f"{v:.2f}" for v in self.centre)
        return f"obstacle {self.index} ({self.kind} at [{c}])"

    @property
    def transform(self) -> coal.Transform3s:
        return coal.Transform3s(self.oMo[:3, :3].copy(), self.oMo[:3, 3].copy())

    def contains(self, points_world: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """(N,) bool: the points lie inside by more than ``tol`` (m); a mesh contains none."""
        P = np.asarray(points_world, dtype=float).reshape(-1, 3)
        p = (P - self.oMo[:3, 3]) @ self.oMo[:3, :3]  # in its frame
        if self.kind == "box":
            return np.all(np.abs(p) < 0.5 * np.asarray(self.size) - tol, axis=1)
        if self.kind == "cylinder":
            r, h = self.size
            return (np.hypot(p[:, 0], p[:, 1]) < r - tol) & (np.abs(p[:, 2]) < 0.5 * h - tol)
        if self.kind == "hull":
            eq = _hull_equations(self)
            return np.all(p @ eq[:, :3].T + eq[:, 3] < -tol, axis=1)
        if self.kind == "octree":
            c, half = self.cells[:, :3], 0.5 * self.cells[:, 3]
            inside = np.all(np.abs(p[:, None, :] - c[None]) < (half - tol)[None, :, None], axis=2)
            return inside.any(axis=1)
        return np.zeros(len(P), dtype=bool)

    def distance_bound(self, points_world: np.ndarray) -> np.ndarray:
        """(N,) an upper bound of each point's signed distance to the obstacle (m, negative
        inside): a point whose bound is below ``d`` is nearer than ``d`` (or inside).

        Exact for a box and a cylinder (their signed distance functions); an octree's is the
        smallest over its cells' boxes (the union is at least as near as each cell); a
        hull's is exact inside (the largest of its facet planes' signed distances) and
        ``inf`` outside (the planes only bound it from below there); a mesh (a surface)
        has none (``inf``). Each is 1-Lipschitz where finite: a point moved by ``e`` changes
        it by at most ``e`` (so a bound below ``d - e`` keeps the moved point nearer than ``d``).
        """
        P = np.asarray(points_world, dtype=float).reshape(-1, 3)
        return self.local_distance_bound((P - self.oMo[:3, 3]) @ self.oMo[:3, :3])

    def local_distance_bound(self, p: np.ndarray) -> np.ndarray:
        """:meth:`distance_bound` of points ``p`` (N,3) given in the obstacle's own frame."""
        if self.kind == "box":
            return _box_sdf(p, 0.5 * np.asarray(self.size, dtype=float))
        if self.kind == "cylinder":
            r, h = (p.dtype.type(v) for v in self.size)
            d = np.stack([np.hypot(p[:, 0], p[:, 1]) - r, np.abs(p[:, 2]) - h / 2], axis=1)
            return (np.linalg.norm(np.maximum(d, 0.0), axis=1)
                    + np.minimum(d.max(axis=1), 0.0))
        if self.kind == "hull":
            eq = _hull_equations(self)
            s = (p @ eq[:, :3].T + eq[:, 3]).max(axis=1)
            return np.where(s <= 0.0, s, np.inf)
        if self.kind == "octree":
            out = np.full(len(p), np.inf)
            c, half = self.cells[:, :3], 0.5 * self.cells[:, 3]
            for k0 in range(0, len(c), 256):
                q = (np.abs(p[:, None, :] - c[None, k0:k0 + 256])
                     - half[None, k0:k0 + 256, None])
                d = (np.linalg.norm(np.maximum(q, 0.0), axis=2)
                     + np.minimum(q.max(axis=2), 0.0))
                out = np.minimum(out, d.min(axis=1))
            return out
        return np.full(len(p), np.inf)


    @property
    def local_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` (3,) each: an axis-aligned box of the obstacle in its own frame (m)."""
        if self.kind in ("box", "cylinder"):
            h = (0.5 * np.asarray(self.size, dtype=float) if self.kind == "box" else
                 np.array([self.size[0], self.size[0], 0.5 * self.size[1]], dtype=float))
            return -h, h
        if self.kind == "octree":
            c, half = self.cells[:, :3], 0.5 * self.cells[:, 3:4]
            return (c - half).min(axis=0), (c + half).max(axis=0)
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def _box_sdf(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(N,) the signed distance of points ``p`` (N,3) to the box of half sides ``half`` at
    the origin (its axes the frame's)."""
    q = np.abs(p) - np.asarray(half, dtype=p.dtype)
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


_EQUATIONS: dict[int, tuple[Obstacle, np.ndarray]] = {}


def _hull_equations(ob: Obstacle) -> np.ndarray:
    """(F,4) outward facet planes ``n . p + d <= 0`` of a hull obstacle (cached)."""
    hit = _EQUATIONS.get(id(ob))
    if hit is None:
        from scipy.spatial import ConvexHull

        hit = _EQUATIONS[id(ob)] = (ob, ConvexHull(ob.vertices).equations)
    return hit[1]


def _vec3s(points: np.ndarray) -> coal.StdVec_Vec3s:
    out = coal.StdVec_Vec3s()
    out.extend([np.asarray(p, dtype=float) for p in points])
    return out


def _box_corners(size) -> np.ndarray:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return signs * 0.5 * np.asarray(size, dtype=float)


def read_mesh(path, scale: float, file: str, key_path: str) -> tuple[np.ndarray, np.ndarray]:
    """(V,3) vertices (scaled, m) and (F,3) triangles of a mesh file, read with open3d.

    Raises:
        PlanError: The file is not a readable mesh with triangles.
    """
    import open3d as o3d

    mesh = o3d.io.read_triangle_mesh(str(path))
    V = np.asarray(mesh.vertices, dtype=float) * float(scale)
    F = np.asarray(mesh.triangles, dtype=np.int64)
    if len(V) < 3 or len(F) == 0 or not np.all(np.isfinite(V)):
        raise PlanError(file, key_path, "a mesh file with triangles (STL, OBJ or PLY)",
                        f"{path.name}: {len(V)} vertices, {len(F)} triangles")
    return V, F


def _bvh(V: np.ndarray, F: np.ndarray) -> coal.BVHModelOBBRSS:
    m = coal.BVHModelOBBRSS()
    m.beginModel(len(F), len(V))
    m.addVertices(np.ascontiguousarray(V))
    m.addTriangles(np.ascontiguousarray(F))
    m.endModel()
    return m


def plan_obstacles(specs, file: str) -> tuple[Obstacle, ...]:
    """The obstacles of ``environment.obstacles`` (:class:`plan.ObstacleSpec`), in order."""
    out = []
    for i, s in enumerate(specs):
        oMo = s.pose.matrix()
        source = f"plan {s.key_path}"
        if s.kind == "box":
            geom, V, F = coal.Box(*s.size), _box_corners(s.size), None
            size = s.size
        elif s.kind == "cylinder":
            geom, V, F = coal.Cylinder(*s.size), np.zeros((0, 3)), None
            size = s.size
        else:
            V, F = read_mesh(s.mesh, s.scale, file, f"{s.key_path}.path")
            geom = _bvh(V, F)
            size = tuple(float(e) for e in V.max(axis=0) - V.min(axis=0))
        out.append(Obstacle(i, s.kind, oMo, tuple(float(v) for v in size), source, geom, V, F,
                            mesh=None if s.mesh is None else str(s.mesh), scale=s.scale))
    return tuple(out)


def cluster_obstacles(clusters, table_height: float, first_index: int,
                      flat: list | None = None) -> tuple[Obstacle, ...]:
    """One hull obstacle per camera cluster that stands on the table (its lowest point within
    :data:`STANDING_GAP` of it): the convex hull of its points and of their footprint on the
    table plane (from the table up). A cluster that does not (a shelf board, an overhang: what
    is under it was not seen as filled), or whose hull is flat, is no hull: its points go to
    ``flat``, for the octree of the stray points.

    Args:
        clusters: ``(cluster number, (N,3) world points)`` per cluster that is not the object.
        table_height: The table plane's height (m).
        first_index: Index of the first one (after the plan's obstacles).
        flat: Where the points of the clusters that are no hull go (for :func:`stray_obstacle`).
    """
    from scipy.spatial import ConvexHull, QhullError

    out = []
    for k, pts in clusters:
        pts = np.asarray(pts, dtype=float)
        if len(pts) < HULL_MIN_POINTS:
            continue
        if float(pts[:, 2].min()) - table_height > STANDING_GAP:
            logger.debug("cluster %d: %.3f m above the table, its points go to the octree", k,
                         float(pts[:, 2].min()) - table_height)
            if flat is not None:
                flat.append(pts)
            continue
        foot = pts.copy()
        foot[:, 2] = table_height
        P = np.vstack([pts, foot])
        c = P.mean(axis=0)
        try:
            hull = ConvexHull(P - c)
        except QhullError:  # flat: a wire or a pole and its footprint; cells of points instead
            logger.debug("cluster %d: flat hull, its points go to the octree", k)
            if flat is not None:
                flat.append(pts)
            continue
        V = (P - c)[hull.vertices]
        # re-index the facets onto V (hull.simplices index P)
        remap = {int(v): n for n, v in enumerate(hull.vertices)}
        F = np.array([[remap[int(a)] for a in tri] for tri in hull.simplices], dtype=np.int64)
        oMo = np.eye(4)
        oMo[:3, 3] = c
        geom = coal.Convex.convexHull(_vec3s(V), False, None)
        size = tuple(float(e) for e in V.max(axis=0) - V.min(axis=0))
        out.append(Obstacle(first_index + len(out), "hull", oMo, size, f"camera cluster {k}",
                            geom, V, F))
    return tuple(out)


def _cube_mesh(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(8K,3) corners and (12K,3) triangles of the K boxes ``(x, y, z, side)`` (drawing)."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    tris = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                     [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    V = (cells[:, None, :3] + 0.5 * cells[:, None, 3:4] * signs[None]).reshape(-1, 3)
    F = (tris[None] + 8 * np.arange(len(cells))[:, None, None]).reshape(-1, 3)
    return V, F.astype(np.int64)


def stray_obstacle(points: np.ndarray, resolution: float, index: int) -> Obstacle | None:
    """The octree obstacle of a raw scene's stray points (world, m), or None without points.

    Its frame is the world's, moved to the points' centroid; ``cells`` are the octree's
    occupied boxes (``coal.OcTree.toBoxes``: leaves of ``resolution``, merged where full)."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(P) == 0:
        return None
    c = P.mean(axis=0)
    geom = coal.makeOctree(np.ascontiguousarray(P - c), float(resolution))
    boxes = np.asarray(geom.toBoxes(), dtype=float).reshape(-1, 6)
    cells = boxes[:, :4].copy()
    V, F = _cube_mesh(cells)
    oMo = np.eye(4)
    oMo[:3, 3] = c
    size = tuple(float(e) for e in V.max(axis=0) - V.min(axis=0))
    return Obstacle(index, "octree", oMo, size, f"camera stray points ({len(P)} in "
                    f"{len(cells)} cells of {resolution * 1e3:g} mm)", geom, V, F, cells=cells)


def obstacle_entry(ob: Obstacle) -> dict:
    """An obstacle as ``report.json`` ``scene.obstacles`` lists it."""
    rpy = np.degrees(matrix_to_rpy(ob.oMo[:3, :3]))
    entry = {
        "index": ob.index,
        "kind": ob.kind,
        "name": ob.name,
        "pose": {"xyz": [round(float(v), 5) for v in ob.centre],
                 "rpy_deg": [round(float(v), 4) for v in rpy]},
        "size": [round(float(v), 5) for v in ob.size],
        "source": ob.source,
    }
    if ob.kind == "mesh":
        entry["mesh"] = ob.mesh
        entry["scale"] = ob.scale
    if ob.kind == "hull":
        entry["vertices"] = np.round(ob.vertices, 5).tolist()  # in its frame
    if ob.kind == "octree":
        entry["cells"] = np.round(ob.cells, 5).tolist()  # (x, y, z, side) in its frame
    return entry
