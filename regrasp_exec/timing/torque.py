"""The planner's joint torque model: inverse dynamics along a path, with the held object.

Along a geometric path ``q(s)`` timed by ``s(t)`` (``qd = q' sd``, ``qdd = q'' sd^2 + q' sdd``)
the inverse dynamics (RNEA) are linear in ``x = sd^2`` and ``u = sdd``:

    tau(s) = A(s) u + B(s) x + C(s)
    A = M(q) q'                       = RNEA(q, 0, q') - g(q)
    B = M(q) q'' + C(q, q') q'        = RNEA(q, q', q'') - g(q)
    C = g(q)                          = RNEA(q, 0, 0)

so a bound ``|tau| <= tau_max`` is one more pair of linear constraints per grid point
of the time-optimal law (:mod:`.topp`), as velocity and acceleration are (TOPP-RA's
general form). ``tau_max`` is ``TORQUE_SHARE`` of the URDF's effort limits (87 / 12 N m
on the Panda and the FR3): the rest is left to the controller's feedback, which the
executed motion needs on top of the feed-forward torque.

The model is Pinocchio's of the robot file's URDF (links' inertias as published there);
the carried object is a uniform box of the plan's mass rigidly attached to the hand at its
grasp (:class:`Payload`). The physics check (``physics/``) computes its own torques in
MuJoCo and does not use this module.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

__all__ = ["TORQUE_SHARE", "Payload", "TorqueBound", "torque_bound"]

TORQUE_SHARE = 0.9
"""Share of each joint's effort limit the planned (feed-forward) torque may use."""


@dataclass(frozen=True)
class Payload:
    """A rigid body held in the hand, in the TCP frame.

    Attributes:
        mass: kg.
        tcp_com: (3,) centre of mass in the TCP frame (m).
        tcp_inertia: (3,3) rotational inertia about the centre of mass, TCP axes (kg m^2).
    """

    mass: float
    tcp_com: tuple[float, float, float]
    tcp_inertia: tuple[tuple[float, ...], ...]

    @staticmethod
    def box(mass: float, extents, objMtcp: np.ndarray) -> Payload:
        """A uniform box of ``extents`` (3,) (m), its centre the object frame's origin,
        held at ``objMtcp`` (4,4; the TCP in the object frame)."""
        ex = np.asarray(extents, dtype=float)
        I_obj = mass / 12.0 * np.diag([ex[1] ** 2 + ex[2] ** 2, ex[0] ** 2 + ex[2] ** 2,
                                       ex[0] ** 2 + ex[1] ** 2])
        tcpMobj = np.linalg.inv(np.asarray(objMtcp, dtype=float))
        R = tcpMobj[:3, :3]
        tcpI = R @ I_obj @ R.T
        return Payload(float(mass), tuple(float(v) for v in tcpMobj[:3, 3]),
                       tuple(tuple(float(v) for v in row) for row in tcpI))


@dataclass(frozen=True, eq=False)
class TorqueBound:
    """Inverse dynamics of a robot's arm joints (fingers at rest) with an optional payload.

    Attributes:
        model: Pinocchio model (a copy of the robot's, the payload added to the TCP's joint).
        q_full: A full configuration template (fingers at ``opening``).
        arm_q_idx, arm_v_idx: Arm joint indices in ``q`` and ``v``.
        tau_max: (n,) bound on each arm joint's torque (N m): ``share`` of the effort limits.
        effort: (n,) the URDF's effort limits (N m).
    """

    model: object
    q_full: np.ndarray
    arm_q_idx: np.ndarray
    arm_v_idx: np.ndarray
    tau_max: np.ndarray
    effort: np.ndarray

    def _rnea(self, q, v, a):
        import pinocchio as pin

        model, data = self.model, self.model.createData()
        qf = np.tile(self.q_full, (len(q), 1))
        qf[:, self.arm_q_idx] = q
        nv = model.nv
        vf = np.zeros(nv)
        af = np.zeros(nv)
        out = np.empty((len(q), len(self.arm_v_idx)))
        iv = self.arm_v_idx
        for k in range(len(q)):
            vf[iv] = v[k]
            af[iv] = a[k]
            out[k] = pin.rnea(model, data, qf[k], vf, af)[iv]
        return out

    def torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Arm joint torques (T,n) of the motion ``q, qd, qdd`` (T,n) each."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return self._rnea(q, np.atleast_2d(qd), np.atleast_2d(qdd))

    def coefficients(self, q: np.ndarray, d1: np.ndarray, d2: np.ndarray):
        """``A, B, C`` (N,n) each at path points ``q`` with ``q' = d1``, ``q'' = d2`` (module doc)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        z = np.zeros_like(q)
        C = self._rnea(q, z, z)
        A = self._rnea(q, z, d1) - C
        B = self._rnea(q, d1, d2) - C
        return A, B, C

    def effort_fraction(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> float:
        """Peak |tau| / effort limit of the motion over its samples and joints."""
        if len(q) == 0:
            return 0.0
        return float((np.abs(self.torques(q, qd, qdd)) / self.effort).max())


def torque_bound(robot, payload: Payload | None = None, opening: float = 0.0,
                 share: float = TORQUE_SHARE) -> TorqueBound:
    """The :class:`TorqueBound` of ``robot`` (:class:`kinematics.robots.Robot`) holding
    ``payload`` (None: nothing), at ``share`` of the URDF's effort limits (cached)."""
    return _bound(robot, payload, round(float(opening), 6), float(share))


@functools.lru_cache(maxsize=64)
def _bound(robot, payload, opening, share):
    import pinocchio as pin

    model = pin.Model(robot.model)
    if payload is not None:
        fr = robot.model.frames[robot.tcp_frame_id]
        jMtcp = fr.placement
        com = np.asarray(payload.tcp_com, dtype=float)
        tcpI = np.asarray(payload.tcp_inertia, dtype=float)
        inertia_tcp = pin.Inertia(payload.mass, com, tcpI)
        model.appendBodyToJoint(fr.parentJoint, inertia_tcp, jMtcp)
    effort = np.asarray(robot.model.effortLimit, dtype=float)[robot.arm_v_idx]
    return TorqueBound(model=model, q_full=robot.full_q(np.zeros(len(robot.arm_q_idx)), opening),
                       arm_q_idx=np.asarray(robot.arm_q_idx), arm_v_idx=np.asarray(robot.arm_v_idx),
                       tau_max=share * effort, effort=effort)

