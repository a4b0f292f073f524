"""Walking the arm's self-motion at a fixed TCP pose, to a configuration a check accepts.

The Panda has 7 joints and a TCP pose fixes 6: the inverse-kinematics solutions of one
pose lie on one-dimensional self-motion manifolds (the "elbow angle" of each branch). A
solution whose elbow (or forearm) hits an obstacle often has a neighbour on its manifold
that clears it. :func:`self_motion_escape` follows the manifold from a rejected solution
in both directions: each step moves the joints along the null space of the 6x7 Jacobian
(a unit vector, its sign kept from step to step, scaled to ``step`` rad on the joint that
moves most), then a few damped least-squares corrections bring the TCP back onto the
pose; a step that reaches a joint limit or loses the pose ends that direction. In each
direction the walk goes on a few steps past the first configuration the check accepts,
while it accepts them, and returns the last: the first lies on the boundary of the free
stretch (the path's neighbouring samples, continued from it, would mostly fall back into
the collision), the last is clear of it by a few steps of joint motion.

Deterministic and bounded: at most ``2 * max_steps`` steps of ``correct_iters``
corrections and one check each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ik_step import ArmKinematics

__all__ = ["DEFAULT_ESCAPE", "EscapeSettings", "self_motion_escape"]


@dataclass(frozen=True)
class EscapeSettings:
    """Constants of :func:`self_motion_escape`.

    Attributes:
        step: Joint motion of one step along the self-motion (rad, largest joint).
        max_steps: Steps per direction before it gives up.
        correct_iters: Damped least-squares corrections back onto the pose per step.
        deeper: Steps walked on past the first accepted configuration, while accepted; the
            last accepted one is returned.
    """

    step: float = 0.05
    max_steps: int = 24
    correct_iters: int = 3
    deeper: int = 4


DEFAULT_ESCAPE = EscapeSettings()


def self_motion_escape(kin: ArmKinematics, oMt, q0: np.ndarray, valid,
                       settings: EscapeSettings = DEFAULT_ESCAPE) -> list[np.ndarray]:
    """Accepted configurations on the self-motion of ``q0`` at the TCP pose ``oMt``.

    Args:
        kin: The arm's kinematics (:class:`ik_step.ArmKinematics`, its IK tolerances).
        oMt: Target TCP pose (``pin.SE3``) that ``q0`` reaches.
        q0: (7,) configuration at the pose, rejected by ``valid``.
        valid: ``valid(q (7,)) -> bool``.
        settings: Step size and bounds.

    Returns:
        Up to two configurations (one per direction, the ``+`` direction's first), each
        within the joint limits, at the pose to the IK's tolerance, and accepted by
        ``valid``.
    """
    s = settings
    out: list[np.ndarray] = []
    for sign in (1.0, -1.0):
        q = np.asarray(q0, dtype=float).copy()
        prev = None
        first = last = None  # the first and the last accepted configuration
        for _ in range(s.max_steps):
            err, J, pos, rot = kin.evaluate(q, oMt)
            v = _null(J)
            if prev is None:
                v = sign * v
            elif float(v @ prev) < 0.0:
                v = -v
            prev = v
            q = q + (s.step / float(np.abs(v).max())) * v
            if (q < kin.lo).any() or (q > kin.hi).any():
                break
            for _ in range(s.correct_iters):
                err, J, pos, rot = kin.evaluate(q, oMt)
                if kin.within(pos, rot, inner=True):
                    break
                q, blocked, _ = kin.step(q, err, J, None)
                if blocked is not None:
                    break
            err, J, pos, rot = kin.evaluate(q, oMt)
            if not kin.within(pos, rot) or (q <= kin.lo).any() or (q >= kin.hi).any():
                break
            if valid(q):
                if first is None:
                    first = q.copy()
                last = q.copy()
                if np.abs(q - first).max() >= s.deeper * s.step:
                    break
            elif first is not None:
                break  # the free stretch ended
        if last is not None:
            out.append(last)
    return out


def _null(J: np.ndarray) -> np.ndarray:
    """Unit vector of the null space of a 6x7 Jacobian (its last right singular vector of
    the full decomposition)."""
    return np.linalg.svd(J, full_matrices=True)[2][-1]

