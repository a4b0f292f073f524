"""The plan's own object motion against the obstacles: does a segment sweep the object into one?

Whatever grasp and arm motion the planner finds, the object follows the plan's screws: a
segment whose screw carries the object into an obstacle makes the task impossible.
:func:`object_sweep_hit` samples each segment's screw so densely that no point of the
object moves more than ``resolution`` (default :data:`SWEEP_RESOLUTION_M`) between two
samples: under a constant screw every point moves at a constant speed, largest at a
corner of the object's box (the speed ``|u x (p - r)| + |h|`` per radian is a convex
function of ``p``), so ``n = ceil(path of the fastest corner / resolution)`` uniform samples
do. At each sample:

- a box object (``object.shape: box``, its box is the object) is a ``coal.Box``, and its
  signed distance to each obstacle is coal's (GJK/EPA for box, cylinder and hull, the
  triangles for a mesh);
- any other object (a cylinder, a cloud) is the convex hull of its points
  (``ObjectModel.points_body``, a ``coal.Convex``): the points lie on the object's surface
  and the object is convex (a box or a cylinder, as the metric models it), so their hull
  lies inside the object, and a hull that overlaps an obstacle is an object that does.

A hit at a sample is a pose of the plan's own motion where the object overlaps the
obstacle by more than :data:`SWEEP_TOL_M`: that is certain, for every grasp. No hit
says nothing more than "none at the samples": between two samples the object may
overlap by at most the resolution (a point moves at most that far). The hits are the
certificates (``certified: true``); the planner's dense carry check still checks
the held object against every obstacle between these samples.
"""

from __future__ import annotations

import math

import coal
import numpy as np

from ..plan.screws import screw_displace

__all__ = ["SWEEP_RESOLUTION_M", "SWEEP_TOL_M", "SweepHit", "object_sweep_hit"]

SWEEP_RESOLUTION_M = 0.001
"""Largest motion (m) of any object point between two checked samples of a segment."""
SWEEP_TOL_M = 1e-4
"""An overlap deeper than this (m) is a collision (coal's distances are exact far below it)."""


def _corners(extents) -> np.ndarray:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return signs * 0.5 * np.asarray(extents, dtype=float)


def samples_needed(seg, extents, resolution: float) -> int:
    """Uniform samples of ``seg`` so that no point of the object's box moves more than
    ``resolution`` between two (the fastest corner's path length over the resolution)."""
    s = seg.screw
    P = _corners(extents) @ seg.start_pose[:3, :3].T + seg.start_pose[:3, 3]
    if not math.isfinite(s.pitch) or abs(s.angle) < 1e-12:  # a translation
        path = abs(s.distance)
    else:
        u = np.asarray(s.axis, dtype=float)
        arm = np.linalg.norm(np.cross(u, P - np.asarray(s.point, dtype=float)), axis=1)
        path = float(abs(s.angle) * np.hypot(arm, s.pitch).max())
    return max(1, int(math.ceil(path / resolution)))


class SweepHit:
    """Where a segment moves the object into an obstacle.

    Attributes:
        segment: Segment index; kind its kind.
        obstacle: The :class:`perception.obstacles.Obstacle`.
        fraction: Screw fraction of the first colliding sample.
        depth: Overlap there (m): coal's penetration depth.
        samples, resolution: How the segment was checked.
    """

    def __init__(self, segment: int, kind: str, obstacle, fraction: float, depth: float,
                 samples: int, resolution: float, points: bool):
        self.segment, self.kind, self.obstacle = segment, kind, obstacle
        self.fraction, self.depth = fraction, depth
        self.samples, self.resolution, self.points = samples, resolution, points

    @property
    def text(self) -> str:
        what = (f"the hull of its points {self.depth * 1e3:.1f} mm deep" if self.points else
                f"{self.depth * 1e3:.1f} mm deep")
        return (f"segment {self.segment} ({self.kind}) moves the object into "
                f"{self.obstacle.name} ({self.obstacle.source}) at {100 * self.fraction:.0f} % "
                f"({what}): the plan's own object motion, whatever the grasp (checked at "
                f"{self.samples + 1} poses, no object point moving more than "
                f"{self.resolution * 1e3:g} mm between two)")


def object_sweep_hit(segments, extents, obstacles, *, box_object: bool,
                     points_body: np.ndarray | None = None,
                     resolution: float = SWEEP_RESOLUTION_M) -> SweepHit | None:
    """The first sample of the first segment whose object overlaps an obstacle, or None.

    Args:
        segments: The segments (``plan.screws.Segment``: screw, start pose, kind).
        extents: The object's box extents (m); its frame is the segments' pose frame.
        obstacles: The :class:`Obstacle` s.
        box_object: The object is its box (a coal.Box is checked); else the convex hull of
            ``points_body`` (N,3, box frame) is.
        resolution: Largest motion of an object point between two samples (m).
    """
    if not obstacles:
        return None
    ext = np.asarray(extents, dtype=float)
    rho = 0.5 * float(np.linalg.norm(ext))
    if box_object:
        shape = coal.Box(*ext)
    else:
        from scipy.spatial import ConvexHull

        pts = np.asarray(points_body, dtype=float)
        pts = pts[ConvexHull(pts).vertices]
        verts = coal.StdVec_Vec3s()
        verts.extend([p for p in pts])
        shape = coal.Convex.convexHull(verts, False, None)
        rho = float(np.linalg.norm(pts, axis=1).max())
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    for seg in segments:
        n = samples_needed(seg, ext, resolution)
        fr = np.linspace(0.0, 1.0, n + 1)
        poses = np.array([screw_displace(seg.screw, seg.start_pose, float(f)) for f in fr])
        centres = poses[:, :3, 3]
        first = None  # (sample, obstacle, depth) of the earliest overlap in this segment
        for ob in obstacles:
            near = np.linalg.norm(centres - ob.centre, axis=1) <= rho + ob.radius + 1e-6
            for k in np.flatnonzero(near):
                if first is not None and k >= first[0]:
                    break
                M = poses[k]
                res.clear()
                d = -float(coal.distance(shape, coal.Transform3s(M[:3, :3].copy(),
                                                                 M[:3, 3].copy()),
                                         ob.geometry, ob.transform, req, res))
                hit = d > SWEEP_TOL_M
                if hit:
                    first = (int(k), ob, d)
                    break
        if first is not None:
            k, ob, d = first
            return SweepHit(seg.index, seg.kind, ob, float(fr[k]), d, n, resolution,
                            not box_object)
    return None
