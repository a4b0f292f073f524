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

from .memo import by_value

__all__ = ["TORQUE_SHARE", "Payload", "TorqueBound", "torque_bound"]

TORQUE_SHARE = 0.9
"""Share of each joint's effort limit the planned (feed-forward) torque may use."""
GRIP_SHARE = 0.5
"""Share of the pads' torsional capacity about the closing line that the carried object's
gravity and inertia may use (the rest for the table's friction and contact forces in a
slide or a pivot, which this model does not have)."""
ROOM_FLOOR = (0.02, 0.25)
"""Where the static torque alone uses the bound up (gravity), the dynamic torque still gets
this share of it, of an arm joint's and of the grip's (slowing down cannot help there)."""


@dataclass(frozen=True)
class Payload:
    """A rigid body held in the hand, in the TCP frame.

    Attributes:
        mass: kg.
        tcp_com: (3,) centre of mass in the TCP frame (m).
        tcp_inertia: (3,3) rotational inertia about the centre of mass, TCP axes (kg m^2).
        grip_torsion: The torque (N m) the two pads hold about the closing line (the TCP's
            y axis) by their torsional friction, ``2 mu r_pad F``; None: not bounded.
        extents: The box's extents (m) (where it may touch the table).
        tcpMobj: (4,4) the box in the TCP frame, as nested tuples.
        table: ``(mu_table, table_z)``: where the box touches the table, its friction's
            torque about the closing line lowers the grip's bound; None: not counted.
    """

    mass: float
    tcp_com: tuple[float, float, float]
    tcp_inertia: tuple[tuple[float, ...], ...]
    grip_torsion: float | None = None
    extents: tuple[float, float, float] | None = None
    tcpMobj: tuple | None = None
    table: tuple[float, float] | None = None

    @staticmethod
    def box(mass: float, extents, objMtcp: np.ndarray, grip_torsion: float | None = None,
            table: tuple[float, float] | None = None) -> Payload:
        """A uniform box of ``extents`` (3,) (m), its centre the object frame's origin,
        held at ``objMtcp`` (4,4; the TCP in the object frame); ``table``: ``(mu_table,
        table_z)`` (see the attributes)."""
        ex = np.asarray(extents, dtype=float)
        I_obj = mass / 12.0 * np.diag([ex[1] ** 2 + ex[2] ** 2, ex[0] ** 2 + ex[2] ** 2,
                                       ex[0] ** 2 + ex[1] ** 2])
        tcpMobj = np.linalg.inv(np.asarray(objMtcp, dtype=float))
        R = tcpMobj[:3, :3]
        tcpI = R @ I_obj @ R.T
        return Payload(float(mass), tuple(float(v) for v in tcpMobj[:3, 3]),
                       tuple(tuple(float(v) for v in row) for row in tcpI),
                       None if grip_torsion is None else float(grip_torsion),
                       tuple(float(v) for v in ex),
                       tuple(tuple(float(v) for v in row) for row in tcpMobj),
                       None if table is None else (float(table[0]), float(table[1])))


@dataclass(frozen=True, eq=False)
class TorqueBound:
    """Inverse dynamics of a robot's arm joints (fingers at rest) with an optional payload.

    With a payload whose ``grip_torsion`` is given, the payload hangs on one more joint, a
    revolute joint about the closing line at the TCP that never moves: its torque is what
    the pads must hold about that line (the last row of the torques and coefficients).

    Attributes:
        model: Pinocchio model (a copy of the robot's, the payload added at the TCP).
        q_full: A full configuration template (fingers at ``opening``).
        arm_q_idx, arm_v_idx: Arm joint indices in ``q`` and ``v``.
        tau_max: (m,) bound on each arm joint's torque (N m): ``share`` of the effort limits;
            then the grip's, ``GRIP_SHARE`` of ``grip_torsion``.
        effort: (m,) the URDF's effort limits (N m), then ``grip_torsion``.
        floor: (m,) the room each row keeps for the dynamic torque (:data:`ROOM_FLOOR`).
        out_v_idx: (m,) the rows' indices in ``v`` (the arm's, then the grip's).
        tcp_frame: The TCP's frame id.
        mass: The payload's mass (kg; 0 without one).
        table: ``(mu_table, table_z, extents, tcpMobj (4,4))`` of a payload with ``table``.
    """

    model: object
    q_full: np.ndarray
    arm_q_idx: np.ndarray
    arm_v_idx: np.ndarray
    tau_max: np.ndarray
    effort: np.ndarray
    floor: np.ndarray
    out_v_idx: np.ndarray
    tcp_frame: int = 0
    mass: float = 0.0
    table: tuple | None = None

    def _full(self, q, *arm):
        """Full configurations (T,nq) for arm configurations ``q`` (T,n), and full velocity
        vectors (T,nv) for each arm one of ``arm`` (T,n) (zero on the other joints)."""
        qf = np.tile(self.q_full, (len(q), 1))
        qf[:, self.arm_q_idx] = q
        out = [qf]
        for x in arm:
            xf = np.zeros((len(q), self.model.nv))
            xf[:, self.arm_v_idx] = x
            out.append(xf)
        return out

    def _rnea(self, q, v, a):
        import pinocchio as pin

        model, data = self.model, self.model.createData()
        qf, vf, af = self._full(q, v, a)
        out = np.empty((len(q), model.nv))
        rnea = pin.rnea
        for k, (qk, vk, ak) in enumerate(zip(qf, vf, af)):
            out[k] = rnea(model, data, qk, vk, ak)
        return out[:, self.out_v_idx]

    def _rnea3(self, q, d1, d2):
        """``_rnea(q, 0, 0)``, ``_rnea(q, 0, d1)`` and ``_rnea(q, d1, d2)`` in one pass over
        the configurations (each call is a function of its inputs alone: the same numbers)."""
        import pinocchio as pin

        model, data = self.model, self.model.createData()
        qf, v1, a2 = self._full(q, d1, d2)
        zero = np.zeros(model.nv)
        out = np.empty((3, len(q), model.nv))
        o0, o1, o2 = out
        rnea = pin.rnea
        for k, (qk, vk, ak) in enumerate(zip(qf, v1, a2)):
            o0[k] = rnea(model, data, qk, zero, zero)
            o1[k] = rnea(model, data, qk, zero, vk)
            o2[k] = rnea(model, data, qk, vk, ak)
        io = self.out_v_idx
        return [o[:, io] for o in out]

    def torques(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Arm joint torques (T,n) of the motion ``q, qd, qdd`` (T,n) each (then the grip's
        about the closing line, with a ``grip_torsion``)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return self._rnea(q, np.atleast_2d(qd), np.atleast_2d(qdd))

    def coefficients(self, q: np.ndarray, d1: np.ndarray, d2: np.ndarray):
        """``A, B, C, L`` (N,m) each at path points ``q`` with ``q' = d1``, ``q'' = d2``
        (module doc); ``L`` the bound at each point: ``tau_max``, the grip's lowered by
        :meth:`table_torque` where the object touches the table."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        C, A, B = self._rnea3(q, np.atleast_2d(d1), np.atleast_2d(d2))
        A, B = A - C, B - C
        L = np.tile(self.tau_max, (len(q), 1))
        if self.table is not None and len(self.out_v_idx) > len(self.arm_v_idx):
            L[:, -1] = np.maximum(L[:, -1] - self.table_torque(q), 0.0)
        return A, B, C, L

    def table_torque(self, q: np.ndarray) -> np.ndarray:
        """Per configuration (N,): the largest torque about the closing line that the
        table's friction may put on the held object (:func:`grasps.torsion.table_torques`)."""
        import pinocchio as pin

        from ..grasps.torsion import table_torques

        mu_t, table_z, extents, tcpMobj = self.table
        data = self.model.createData()
        qf = np.tile(self.q_full, (len(q), 1))
        qf[:, self.arm_q_idx] = q
        oMtcp = np.empty((len(q), 4, 4))
        for k in range(len(q)):
            pin.forwardKinematics(self.model, data, qf[k])
            oMtcp[k] = pin.updateFramePlacement(self.model, data, self.tcp_frame).homogeneous
        return table_torques(oMtcp, oMtcp @ tcpMobj, extents, self.mass, mu_t, table_z)

    @by_value(24, owner=True)
    def fractions(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
                  ) -> tuple[float, float | None]:
        """The motion's peak |tau| / effort limit over its samples and arm joints, and its
        peak torque about the closing line / ``grip_torsion`` (None without one)."""
        n = len(self.arm_v_idx)
        if len(q) == 0:
            return 0.0, None
        r = np.abs(self.torques(q, qd, qdd)) / self.effort
        return float(r[:, :n].max()), (float(r[:, n].max()) if r.shape[1] > n else None)


def torque_bound(robot, payload: Payload | None = None, opening: float = 0.0,
                 share: float = TORQUE_SHARE) -> TorqueBound:
    """The :class:`TorqueBound` of ``robot`` (:class:`kinematics.robots.Robot`) holding
    ``payload`` (None: nothing), at ``share`` of the URDF's effort limits (cached)."""
    return _bound(robot, payload, round(float(opening), 6), float(share))


@functools.lru_cache(maxsize=64)
def _bound(robot, payload, opening, share):
    import pinocchio as pin

    model = pin.Model(robot.model)
    effort = np.asarray(robot.model.effortLimit, dtype=float)[robot.arm_v_idx]
    tau_max = share * effort
    floor = np.full(len(effort), ROOM_FLOOR[0]) * tau_max
    out_v = np.asarray(robot.arm_v_idx)
    q_full = robot.full_q(np.zeros(len(robot.arm_q_idx)), opening)
    table = None
    if payload is not None and payload.table is not None and payload.grip_torsion is not None:
        table = (*payload.table, payload.extents, np.array(payload.tcpMobj, dtype=float))
    if payload is not None:
        fr = robot.model.frames[robot.tcp_frame_id]
        body = pin.Inertia(payload.mass, np.asarray(payload.tcp_com, dtype=float),
                           np.asarray(payload.tcp_inertia, dtype=float))
        if payload.grip_torsion is None:
            model.appendBodyToJoint(fr.parentJoint, body, fr.placement)
        else:
            # the closing line (the TCP's y axis) as a joint that never moves
            jid = model.addJoint(fr.parentJoint, pin.JointModelRY(), fr.placement, "grip_torsion")
            model.appendBodyToJoint(jid, body, pin.SE3.Identity())
            q_full = np.concatenate([q_full, np.zeros(model.nq - len(q_full))])
            out_v = np.append(out_v, model.idx_vs[jid])
            cap = float(payload.grip_torsion)
            effort = np.append(effort, cap)
            tau_max = np.append(tau_max, GRIP_SHARE * cap)
            floor = np.append(floor, ROOM_FLOOR[1] * GRIP_SHARE * cap)
    return TorqueBound(model=model, q_full=q_full, arm_q_idx=np.asarray(robot.arm_q_idx),
                       arm_v_idx=np.asarray(robot.arm_v_idx), tau_max=tau_max, effort=effort,
                       floor=floor, out_v_idx=out_v, tcp_frame=int(robot.tcp_frame_id),
                       mass=0.0 if payload is None else float(payload.mass), table=table)
