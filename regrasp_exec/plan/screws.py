"""Constant screws: SE(3) exp/log, screws from pose pairs, plan skeleton -> segments.

Stage 2 of the pipeline (DESIGN.md sections 3 and 4). Every motion of the plan
skeleton becomes one :class:`Segment`: a constant screw of the object between
two consecutive poses ``g_i``, ``g_{i+1}`` plus the object-environment contacts
the grasp metric needs.

Conventions (docs/INTERFACES.md):

* Poses are 4x4 homogeneous matrices, ``oMb`` = placement of frame b in frame o.
* Twists are spatial (world frame), Pinocchio order ``xi = [v; w]`` (linear first):
  ``oMb = exp(xi) @ oMa``.
* A rotational screw (axis ``u``, point ``r``, pitch ``h`` in m/rad, angle ``theta``)
  has the displacement twist ``theta * [r x u + h u; u]``; a pure translation
  (``pitch = inf``, ``angle = 0``) has ``distance * [u; 0]``.
* Screws built here always have ``angle >= 0`` (rotations) and ``distance >= 0``
  (translations): a negative angle or distance is expressed by flipping the axis,
  which is the same rigid motion. The grasp metric's task direction (force along
  ``u`` or moment about ``u``) therefore always points the way the object moves.

Units: m, rad.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..exceptions import PlanError
from .parse import Motion

logger = logging.getLogger(__name__)

__all__ = [
    "Screw",
    "Segment",
    "box_vertices",
    "exp_se3",
    "log_se3",
    "plan_segments",
    "screw_displace",
    "screw_from_poses",
    "screw_from_twist",
    "screw_twist",
]

EZ = np.array([0.0, 0.0, 1.0])
#: Below this rotation angle (rad) a displacement is treated as a pure translation.
ANGLE_EPS = 1e-9
#: Tolerance (m) of the "motion into the table" check.
TABLE_PENETRATION_TOL = 1e-3
#: Tolerance (m) of the "pivot needs the box resting on the table" check.
RESTING_TOL = 5e-3
#: Intermediate fractions of a motion at which the box is checked against the table.
CHECK_FRACTIONS = tuple(np.linspace(0.0, 1.0, 9)[1:])

_EDGE_DIRECTIONS = {
    "+x": np.array([1.0, 0.0, 0.0]),
    "-x": np.array([-1.0, 0.0, 0.0]),
    "+y": np.array([0.0, 1.0, 0.0]),
    "-y": np.array([0.0, -1.0, 0.0]),
}


# --------------------------------------------------------------------------- SE(3)


def exp_se3(xi: np.ndarray) -> np.ndarray:
    """Exponential map of a twist.

    Args:
        xi: Twist ``[v; w]`` (6,), linear part (m) first, angular part (rad).

    Returns:
        The 4x4 homogeneous transform ``exp(xi^)``.
    """
    return pin.exp6(np.asarray(xi, dtype=float).reshape(6)).homogeneous


def log_se3(M: np.ndarray) -> np.ndarray:
    """Logarithm map of a rigid transform (inverse of :func:`exp_se3`).

    The rotation angle of the result lies in ``[0, pi]``; at exactly ``pi`` the
    axis sign is Pinocchio's choice (both signs give the same transform).

    Args:
        M: 4x4 homogeneous transform (its rotation part must be orthonormal).

    Returns:
        Twist ``[v; w]`` (6,) with ``exp_se3(xi) == M``.
    """
    M = np.asarray(M, dtype=float)
    return np.array(pin.log6(pin.SE3(M[:3, :3], M[:3, 3])).vector)


def _inv(M: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    R = M[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ M[:3, 3]
    return out


# --------------------------------------------------------------------------- screws


@dataclass(frozen=True, eq=False)
class Screw:
    """A constant screw displacement (Chasles): rotation ``angle`` about and ``distance`` along an axis.

    Attributes:
        axis: Unit direction ``u`` of the screw axis, world frame (3,).
        point: Point ``r`` on the axis, the one closest to the world origin (m, (3,));
            unused (zeros) for a pure translation.
        pitch: ``h`` (m/rad); ``inf`` for a pure translation, 0 for a pure rotation.
        angle: Rotation angle ``theta >= 0`` (rad); 0 for a pure translation.
        distance: Translation along the axis (m): ``pitch * angle`` for a rotation,
            the translation length (>= 0) for a pure translation.
    """

    axis: np.ndarray
    point: np.ndarray
    pitch: float
    angle: float
    distance: float

    @property
    def is_translation(self) -> bool:
        """True for a pure translation (infinite pitch)."""
        return bool(np.isinf(self.pitch))

    def as_dict(self) -> dict:
        """Plain-Python form for report.json (``pitch`` inf becomes the string ``"inf"``)."""
        return {
            "axis": [float(x) for x in self.axis],
            "point": [float(x) for x in self.point],
            "pitch": "inf" if self.is_translation else float(self.pitch),
            "angle": float(self.angle),
            "distance": float(self.distance),
        }

    @staticmethod
    def rotation(axis, point, pitch: float, angle: float) -> Screw:
        """A rotational screw from any point on the axis, any axis length, any sign of ``angle``.

        Args:
            axis: Axis direction (3,), any nonzero length.
            point: Any point on the axis (m).
            pitch: Pitch (m/rad), finite.
            angle: Rotation angle (rad); negative flips the axis.

        Raises:
            ValueError: When the axis is (near) zero or the pitch is not finite.
        """
        u = np.asarray(axis, dtype=float).reshape(3)
        n = np.linalg.norm(u)
        if not n > 1e-12 or not np.isfinite(pitch):
            raise ValueError(f"rotation screw needs a nonzero axis and a finite pitch (got {axis}, {pitch})")
        u = u / n
        if angle < 0:
            u, angle = -u, -angle
        p = np.asarray(point, dtype=float).reshape(3)
        r = p - np.dot(p, u) * u
        return Screw(u, r, float(pitch), float(angle), float(pitch * angle))

    @staticmethod
    def translation(direction, distance: float) -> Screw:
        """A pure translation by ``distance`` along ``direction`` (any length, any sign of distance).

        Raises:
            ValueError: When the direction is (near) zero.
        """
        u = np.asarray(direction, dtype=float).reshape(3)
        n = np.linalg.norm(u)
        if not n > 1e-12:
            raise ValueError(f"translation needs a nonzero direction (got {direction})")
        u = u / n
        if distance < 0:
            u, distance = -u, -distance
        return Screw(u, np.zeros(3), float("inf"), 0.0, float(distance))


def screw_twist(screw: Screw) -> np.ndarray:
    """The full displacement twist of a screw (spatial, ``[v; w]``, (6,)).

    ``screw_displace(screw, oMa) == exp_se3(screw_twist(screw)) @ oMa``.
    """
    u = np.asarray(screw.axis, dtype=float)
    if screw.is_translation:
        return np.concatenate([u * screw.distance, np.zeros(3)])
    w = u * screw.angle
    v = np.cross(np.asarray(screw.point, dtype=float), w) + screw.pitch * w
    return np.concatenate([v, w])


def screw_from_twist(xi: np.ndarray) -> Screw:
    """The screw of a spatial displacement twist ``[v; w]`` (m, rad).

    A twist with ``|w| < 1e-9`` is a pure translation (zero twist: distance 0 along +z).
    """
    xi = np.asarray(xi, dtype=float).reshape(6)
    v, w = xi[:3], xi[3:]
    theta = float(np.linalg.norm(w))
    if theta < ANGLE_EPS:
        d = float(np.linalg.norm(v))
        if d < 1e-15:
            return Screw(EZ.copy(), np.zeros(3), float("inf"), 0.0, 0.0)
        return Screw(v / d, np.zeros(3), float("inf"), 0.0, d)
    u = w / theta
    pitch = float(np.dot(u, v)) / theta
    r = np.cross(w, v) / theta**2  # the axis point closest to the origin
    return Screw(u, r, pitch, theta, pitch * theta)


def screw_from_poses(oMa: np.ndarray, oMb: np.ndarray) -> Screw:
    """The constant screw taking pose ``oMa`` to ``oMb`` (log map; angle in ``[0, pi]``).

    Args:
        oMa: Start pose (4x4).
        oMb: End pose (4x4).

    Returns:
        The screw with ``screw_displace(screw, oMa) == oMb``; ``pitch = inf`` for a
        pure translation.
    """
    return screw_from_twist(log_se3(np.asarray(oMb, float) @ _inv(np.asarray(oMa, float))))


def screw_displace(screw: Screw, oMa: np.ndarray, fraction: float = 1.0) -> np.ndarray:
    """Pose after moving ``oMa`` by ``fraction`` of the screw displacement.

    Args:
        screw: The screw (world frame).
        oMa: Start pose (4x4).
        fraction: 0 gives ``oMa``, 1 the full displacement (any real number).

    Returns:
        ``exp(fraction * screw_twist(screw)) @ oMa`` (4x4).
    """
    return exp_se3(fraction * screw_twist(screw)) @ np.asarray(oMa, dtype=float)


# --------------------------------------------------------------------------- segments


@dataclass(frozen=True, eq=False)
class Segment:
    """One constant-screw motion of the object (pair ``g_i``, ``g_{i+1}``).

    Attributes:
        index: 0-based segment index.
        kind: Motion kind (``pivot``, ``slide``, ``pickup``, ``screw``, ``translate``, ``pose``).
        key_path: Where the motion is in the plan file (``motions[2].pivot``).
        screw: The constant screw (world frame).
        start_pose: Object pose at the start (4x4, world).
        end_pose: Object pose at the end (4x4, world).
        env_points: Object-environment point contacts at the start pose (M,3), world (m);
            pivot: the two vertices of the pivot edge; slide: the centre of the bottom
            face; otherwise none (0,3).
        env_sliding: Unit horizontal sliding direction for a slide (3,), zeros when the
            environment contacts are static (or absent).
    """

    index: int
    kind: str
    key_path: str
    screw: Screw
    start_pose: np.ndarray
    end_pose: np.ndarray
    env_points: np.ndarray
    env_sliding: np.ndarray

    @property
    def translation(self) -> bool:
        """True when the segment is a pure translation."""
        return self.screw.is_translation


def box_vertices(oMobj: np.ndarray, extents) -> np.ndarray:
    """The 8 vertices (8,3) of the box of ``extents`` centred at the body origin, in the world (m).

    Vertex ``k`` has body coordinates ``(s0 e0/2, s1 e1/2, s2 e2/2)`` with ``s_i = +1`` when bit
    ``i`` of ``k`` is set, else ``-1``.
    """
    half = 0.5 * np.asarray(extents, dtype=float).reshape(3)
    signs = np.array([[1.0 if (k >> i) & 1 else -1.0 for i in range(3)] for k in range(8)])
    body = signs * half
    oMobj = np.asarray(oMobj, dtype=float)
    return body @ oMobj[:3, :3].T + oMobj[:3, 3]


def _bottom_face(oMobj: np.ndarray) -> tuple[int, float]:
    """Body axis k and sign s such that the face ``x_k = s e_k/2`` is the box's lowest face."""
    zb = oMobj[:3, :3].T @ (-EZ)  # world -z in the body frame
    k = int(np.argmax(np.abs(zb)))
    return k, float(np.sign(zb[k]) or 1.0)


def _bottom_face_points(oMobj: np.ndarray, extents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World corners (4,3) and centre (3,) of the box's lowest face."""
    k, s = _bottom_face(oMobj)
    verts = box_vertices(oMobj, extents)
    idx = [v for v in range(8) if (1.0 if (v >> k) & 1 else -1.0) == s]
    centre_body = np.zeros(3)
    centre_body[k] = s * 0.5 * extents[k]
    centre = oMobj[:3, :3] @ centre_body + oMobj[:3, 3]
    return verts[idx], centre


def _pivot(
    oMc: np.ndarray, extents: np.ndarray, table_height: float, motion: Motion, file: str
) -> tuple[Screw, np.ndarray]:
    """Screw and env contacts (the two edge vertices) of a pivot at the current pose."""
    if motion.edge not in _EDGE_DIRECTIONS:
        raise PlanError(file, motion.key_path + ".edge", "one of +x, -x, +y, -y", motion.edge)
    corners, _ = _bottom_face_points(oMc, extents)
    if np.max(np.abs(corners[:, 2] - table_height)) > RESTING_TOL:
        raise PlanError(
            file,
            motion.key_path,
            f"a pivot of a box resting on the table (bottom face within {RESTING_TOL * 1e3:.0f} mm "
            f"of table height {table_height:.4f} m)",
            f"bottom face corners at z = {np.round(corners[:, 2], 4).tolist()}",
        )
    target = _EDGE_DIRECTIONS[motion.edge]
    k, s = _bottom_face(oMc)
    R = oMc[:3, :3]
    best = None
    for j in range(3):
        if j == k:
            continue
        for sj in (1.0, -1.0):
            n = R[:, j] * sj
            n = n - np.dot(n, EZ) * EZ
            nn = np.linalg.norm(n)
            if nn < 1e-9:
                continue
            n = n / nn
            score = float(np.dot(n, target))
            if best is None or score > best[0] + 1e-12:
                best = (score, j, sj, n)
    assert best is not None  # a box resting on a face always has 4 horizontal side normals
    _, j, sj, n = best
    # the edge: x_k = s e_k/2, x_j = sj e_j/2, free along the third axis m
    m = 3 - k - j
    ends = []
    for sm in (-1.0, 1.0):
        p = np.zeros(3)
        p[k] = s * 0.5 * extents[k]
        p[j] = sj * 0.5 * extents[j]
        p[m] = sm * 0.5 * extents[m]
        ends.append(R @ p + oMc[:3, 3])
    ends = np.array(ends)
    u = np.cross(EZ, n)
    angle = float(np.pi / 2 if motion.angle is None else motion.angle)
    return Screw.rotation(u, ends[0], 0.0, angle), ends


def _motion_screw(
    oMc: np.ndarray, extents: np.ndarray, table_height: float, motion: Motion, file: str
) -> tuple[Screw, np.ndarray | None, np.ndarray, np.ndarray]:
    """(screw, end pose or None, env points, env sliding) of one motion at the current pose."""
    none = np.zeros((0, 3))
    still = np.zeros(3)
    kind = motion.kind
    try:
        if kind == "pivot":
            screw, ends = _pivot(oMc, extents, table_height, motion, file)
            return screw, None, ends, still
        if kind == "slide":
            d = np.asarray(motion.direction, dtype=float)
            if abs(d[2]) > 1e-9 * max(1.0, float(np.linalg.norm(d))):
                raise PlanError(
                    file, motion.key_path + ".direction", "a horizontal direction [x, y, 0]",
                    [float(x) for x in d],
                )
            screw = Screw.translation(d, float(motion.distance))
            _, centre = _bottom_face_points(oMc, extents)
            sliding = screw.axis.copy() if screw.distance > 0 else still
            return screw, None, centre.reshape(1, 3), sliding
        if kind == "pickup":
            return Screw.translation(EZ, float(motion.height)), None, none, still
        if kind == "translate":
            d = np.asarray(motion.direction, dtype=float)
            return Screw.translation(d, float(motion.distance)), None, none, still
        if kind == "screw":
            screw = Screw.rotation(motion.axis, motion.point, float(motion.pitch), float(motion.angle))
            return screw, None, none, still
        if kind == "pose":
            oMn = motion.pose.matrix()
            return screw_from_poses(oMc, oMn), oMn, none, still
    except (TypeError, ValueError) as e:
        raise PlanError(file, motion.key_path, f"a valid {kind} motion ({e})") from None
    raise PlanError(file, motion.key_path, "one of pivot, slide, pickup, screw, translate, pose", kind)


def _check_above_table(
    screw: Screw,
    oMc: np.ndarray,
    oMn: np.ndarray,
    extents: np.ndarray,
    table_height: float,
    motion: Motion,
    file: str,
) -> None:
    for f in CHECK_FRACTIONS:
        M = oMn if f == 1.0 else screw_displace(screw, oMc, f)
        zmin = float(np.min(box_vertices(M, extents)[:, 2]))
        if zmin < table_height - TABLE_PENETRATION_TOL:
            raise PlanError(
                file,
                motion.key_path,
                f"a motion that keeps the object above the table (z >= {table_height:.4f} m, "
                f"tolerance {TABLE_PENETRATION_TOL * 1e3:.0f} mm)",
                f"a box vertex at z = {zmin:.4f} m at {f:.0%} of the motion",
            )


def plan_segments(
    motions,
    oMg1: np.ndarray,
    extents,
    table_height: float,
    file: str = "",
) -> tuple[Segment, ...]:
    """Turn the plan skeleton into constant-screw segments.

    Args:
        motions: The plan's motions (:class:`regrasp_exec.plan.parse.Motion`), in order.
        oMg1: Initial object pose g1 (4x4, world): the bounding-box centre and axes.
        extents: Bounding-box extents in the body frame (3,) (m); the box centre is
            the body origin.
        table_height: Height of the table plane (m).
        file: The plan file, for error messages.

    Returns:
        One :class:`Segment` per motion; segment ``i`` starts where segment ``i-1`` ends.

    Raises:
        PlanError: For a motion into the table (a box vertex more than 1 mm below it at
            the end or at one of 8 evenly spaced fractions of the motion), a pivot of a box
            not resting on the table (bottom face not within 5 mm of it), or a malformed
            motion; the key path of the motion is named.
    """
    extents = np.asarray(extents, dtype=float).reshape(3)
    oMc = np.asarray(oMg1, dtype=float).copy()
    out = []
    for i, motion in enumerate(motions):
        screw, oMn, env_points, env_sliding = _motion_screw(oMc, extents, table_height, motion, file)
        if oMn is None:
            oMn = screw_displace(screw, oMc)
        _check_above_table(screw, oMc, oMn, extents, table_height, motion, file)
        out.append(
            Segment(
                index=i,
                kind=motion.kind,
                key_path=motion.key_path,
                screw=screw,
                start_pose=oMc.copy(),
                end_pose=np.array(oMn, dtype=float),
                env_points=np.asarray(env_points, dtype=float).reshape(-1, 3),
                env_sliding=np.asarray(env_sliding, dtype=float).reshape(3),
            )
        )
        logger.debug("segment %d %s: angle %.4f distance %.4f", i, motion.kind, screw.angle, screw.distance)
        oMc = np.array(oMn, dtype=float)
    return tuple(out)


def rest_problem(oMobj: np.ndarray, extents, table_height: float, tol_m: float = 0.005,
                 tol_rad: float = np.radians(3.0)) -> str | None:
    """None when the box rests stably on a face on the table, else why not."""
    z = box_vertices(oMobj, extents)[:, 2]
    if z.min() > table_height + tol_m:
        return f"it is in the air (lowest corner {100 * (z.min() - table_height):.1f} cm above the table)"
    tilt = float(np.arccos(np.clip(np.max(np.abs(oMobj[2, :3])), -1.0, 1.0)))
    if tilt > tol_rad:
        return f"it is tilted by {np.degrees(tilt):.0f} deg (resting on an edge, it would fall)"
    return None
