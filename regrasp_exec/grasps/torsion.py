"""The torque a grasp must hold about its closing line, against what the pads hold.

Two parallel pads resist a torque about the line through them (the TCP's y axis) only by
their torsional friction, ``mu r F`` each (``r`` the pad's mean radius, 6.9 mm on the
Franka Hand; ``F`` the grasp force): about 0.39 N m for both at mu 0.4 and 70 N. The
grasp metric's soft-finger model (``e_r = 0.2 m``) credits a grasp with 29 times that.

Where the held object slides or pivots on the table, the table's friction (``mu_table m
g``, at the contact) pulls at it at the contact's distance from the closing line; a grasp
high on a tall object turns in the hand at the start of a slide, and once turned the
object's lower edge wedges into the table (measured in the physics check on a Pringles
can grasped 20 cm above the table: the table's normal force rose from 2 N to 55 N, and only
one pad carried the torsion). In the air, gravity pulls at the centre of mass.

:func:`torsion_demand` is the larger of these along a group's segments (quasi-static: the
time law bounds the inertial part, :mod:`timing.torque`); :func:`prefer_holding` moves the
grasps whose demand exceeds ``HOLD_SHARE`` of the pads' capacity behind the others (kept:
when nothing else works they are still tried).
"""

from __future__ import annotations

import numpy as np

__all__ = ["HOLD_SHARE", "CONTACT_M", "prefer_holding", "table_torques", "torsion_capacity",
           "torsion_demand", "torsion_demands"]

HOLD_SHARE = 0.25
"""The quasi-static torque about the closing line a preferred grasp needs, at most, as a
share of both pads' torsional capacity: half of one pad's (one pad carried it all in the
measured slip), the other half left for the inertia and the contact forces."""
CONTACT_M = 0.002
"""The object touches the table where its lowest point is this close to it (m)."""
G = 9.81


def torsion_capacity(mu: float, pad_radius: float, grasp_force: float) -> float:
    """``2 mu r F`` (N m): both pads' torsional friction about the closing line."""
    return 2.0 * float(mu) * float(pad_radius) * float(grasp_force)


def _corners(extents) -> np.ndarray:
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    return signs * 0.5 * np.asarray(extents, dtype=float)


def table_torques(oMtcp: np.ndarray, oMobj: np.ndarray, extents, mass: float,
                  mu_table: float, table_z: float) -> np.ndarray:
    """The largest torque (N m) the table's friction ``mu_table m g`` may put about the
    closing line of each TCP ``oMtcp`` (K,4,4) on the object at ``oMobj`` (K,4,4; a box of
    ``extents``, its centre the object frame's origin): at the centre of its corners within
    ``CONTACT_M`` of the table, times their distance from the line; 0 where it does not
    touch the table. (K,)"""
    oMtcp, oMobj = np.asarray(oMtcp, dtype=float), np.asarray(oMobj, dtype=float)
    P = np.einsum("kij,cj->kci", oMobj[:, :3, :3], _corners(extents)) + oMobj[:, None, :3, 3]
    z = P[:, :, 2]
    low = z.min(axis=1)
    near = z <= low[:, None] + CONTACT_M
    k = (P * near[..., None]).sum(axis=1) / near.sum(axis=1)[:, None]
    lever = np.linalg.norm(np.cross(oMtcp[:, :3, 1], k - oMtcp[:, :3, 3]), axis=1)
    return np.where(low - table_z <= CONTACT_M, mu_table * mass * G * lever, 0.0)


def torsion_demand(objMtcp: np.ndarray, oMobjs, extents, mass: float, mu_table: float,
                   table_z: float) -> float:
    """The largest quasi-static torque (N m) about the closing line of the grasp ``objMtcp``
    (4,4) over the object poses ``oMobjs`` (K,4,4): :func:`table_torques` plus the weight's
    torque about the line."""
    return float(torsion_demands(np.asarray(objMtcp, dtype=float)[None], oMobjs, extents, mass,
                                 mu_table, table_z)[0])


def torsion_demands(objMtcp: np.ndarray, oMobjs, extents, mass: float, mu_table: float,
                    table_z: float) -> np.ndarray:
    """:func:`torsion_demand` of each grasp ``objMtcp`` (C,4,4), in one batch. (C,)"""
    objMtcp = np.asarray(objMtcp, dtype=float).reshape(-1, 4, 4)
    oMobj = np.asarray(oMobjs, dtype=float).reshape(-1, 4, 4)
    C, K = len(objMtcp), len(oMobj)
    if K == 0 or C == 0:
        return np.zeros(C)
    oMtcp = (oMobj[None] @ objMtcp[:, None]).reshape(C * K, 4, 4)
    oMobj = np.broadcast_to(oMobj, (C, K, 4, 4)).reshape(C * K, 4, 4)
    r = oMobj[:, :3, 3] - oMtcp[:, :3, 3]
    weight = np.abs(np.einsum("ki,ki->k", np.cross(r, [0.0, 0.0, -mass * G]), oMtcp[:, :3, 1]))
    table = table_torques(oMtcp, oMobj, extents, mass, mu_table, table_z)
    return (weight + table).reshape(C, K).max(axis=1)


def prefer_holding(cands: list, oMobjs, extents, mass: float, mu_table: float, table_z: float,
                   capacity: float, share: float = HOLD_SHARE) -> tuple[list, int]:
    """``cands`` (each with ``objMtcp``) with those whose :func:`torsion_demand` over
    ``oMobjs`` exceeds ``share * capacity`` moved behind the others, each part in its order;
    and how many were moved."""
    if not len(cands):
        return list(cands), 0
    d = torsion_demands(np.array([c.objMtcp for c in cands]), oMobjs, extents, mass, mu_table,
                        table_z)
    holds = d <= share * capacity
    ok = [c for c, h in zip(cands, holds) if h]
    weak = [c for c, h in zip(cands, holds) if not h]
    return ok + weak, len(weak)
