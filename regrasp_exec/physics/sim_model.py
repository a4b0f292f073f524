"""The MuJoCo model of a planned run: the robot, the table and the object.

Built at run time from what the project already has, nothing is downloaded:

- the robot file's URDF (the Panda of example-robot-data, its ``package://`` paths
  resolved to the installed share folder; the FR3's relative mesh paths to its folder;
  the base and finger bodies named by the robot file's ``links``): 9 joints with their
  limits and effort limits (87 / 12 N m, enforced by MuJoCo), the arm's STL collision meshes, four box pads per finger, and
  the finger mimic as a joint equality (the Franka hand's fingers are coupled). The
  ``.dae`` visuals are skipped;
- the table: the plane ``z = table_height``;
- the object: a free body, the bounding box of the plan (a cylinder's or a cloud's box,
  as the metric models it), with the plan's mass spread uniformly (its centre of mass
  is the box centre, as in the metric).

Contacts follow the metric's models (DESIGN.md section 4). Finger pad / object
contacts have ``condim 4``: Coulomb friction ``mu`` (``environment.friction.gripper``,
or ``--sim-friction``) and torsional friction ``mu * e_r`` in an elliptic cone, which is
the soft-finger cone ``||(fx, fy, mz / e_r)|| <= mu fz`` exactly. Object / table
contacts have ``condim 3`` and ``environment.friction.table``. The object also touches
the hand and links (plain contacts); the robot never touches the table here (the
planner keeps its clearance) nor itself. ``noslip`` iterations remove the creep of
MuJoCo's soft friction, which would otherwise let a held object drift by several
millimetres over a few seconds (measured on ``spam_pour``: 7.7 degrees without them).

Actuators: a motor per arm joint (the torques come from :mod:`regrasp_exec.physics.simulate`'s
computed-torque loop) and one force-limited position actuator on the first finger
joint: through the mimic equality, its force ``2 f_max`` squeezes with ``f_max`` per
finger (``gripper.f_max`` of the robot file).
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass

import mujoco
import numpy as np

from ..exceptions import RobotFileError
from ..kinematics.robots import robot_files

logger = logging.getLogger(__name__)

__all__ = ["SimModel", "SimParams", "build_model"]


@dataclass(frozen=True)
class SimParams:
    """Settings of the physics check.

    Attributes:
        timestep: Simulation step (s); the trajectory's 1 kHz.
        gripper_friction: Overrides the plan's gripper friction (``--sim-friction``).
        joint_bandwidth: Natural frequency of the computed-torque loop (rad/s).
        noslip_iterations: MuJoCo noslip post-solver iterations.
        finger_kp, finger_kv: Finger position gains (N/m, N s/m).
        finger_armature: Reflected inertia of each finger drive (kg).
        squeeze: While grasping, the finger target is this far (m, per finger) inside
            the grasp: the actuator then saturates at its force limit.
        mimic_timeconst: Time constant of the finger coupling (s): stiff, so that the
            fingers centre the object as the coupled Franka fingers do.
        pose_tol_m, pose_tol_rad: A segment ends within these of its planned pose;
            more slip than these in the hand, or off the plan at rest, is a failure.
        contact_loss_s: A finger without contact for this long while carrying has lost it.
    """

    timestep: float = 0.001
    gripper_friction: float | None = None
    joint_bandwidth: float = 200.0
    noslip_iterations: int = 5
    finger_kp: float = 2.0e4
    finger_kv: float = 50.0
    finger_armature: float = 0.05
    squeeze: float = 0.01
    mimic_timeconst: float = 0.002
    pose_tol_m: float = 0.01
    pose_tol_rad: float = math.radians(5.0)
    contact_loss_s: float = 0.05


@dataclass(frozen=True, eq=False)
class SimModel:
    """A compiled model and where its parts are.

    Attributes:
        model: The MuJoCo model.
        arm_qpos, arm_dof: Addresses of the 7 arm joints in ``qpos`` and ``qvel``.
        finger_qpos: Addresses of the two finger joints in ``qpos``.
        object_qpos: Address of the object's free joint in ``qpos`` (xyz, then wxyz).
        tcp_site: Site id of the TCP.
        finger_geoms: Geom ids of the left and the right finger.
        object_geom: Geom id of the object.
        friction: (gripper, table) coefficients used.
        f_max: Finger force limit (N, per finger).
        torque_limit: (7,) arm joint effort limits (N m) that MuJoCo enforces.
    """

    model: mujoco.MjModel
    arm_qpos: np.ndarray
    arm_dof: np.ndarray
    finger_qpos: np.ndarray
    object_qpos: int
    tcp_site: int
    finger_geoms: tuple[tuple[int, ...], tuple[int, ...]]
    object_geom: int
    friction: tuple[float, float]
    f_max: float
    torque_limit: np.ndarray


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _robot_spec(robot_spec) -> mujoco.MjSpec:
    urdf, _, root = robot_files(robot_spec)
    text = urdf.read_text().replace("package://", str(root) + "/")
    # mesh paths relative to the URDF (franka_description's) made absolute
    text = re.sub(r'filename="(?![/])', f'filename="{urdf.parent}/', text)
    return mujoco.MjSpec.from_string(text)


def build_model(robot_spec, oMbase: np.ndarray, table_height: float, extents, oMobj0: np.ndarray,
                mass: float, friction_gripper: float, friction_table: float,
                params: SimParams | None = None) -> SimModel:
    """Build and compile the model of a run.

    Args:
        robot_spec: The robot (:class:`regrasp_exec.plan.parse.RobotSpec`).
        oMbase: Robot base in the world (4x4).
        table_height: The table plane (m).
        extents: (3,) the object's bounding box (m).
        oMobj0: The object's initial pose (4x4, box centre).
        mass: Object mass (kg).
        friction_gripper, friction_table: Coulomb coefficients (the plan's, or an override).
        params: Settings.
    """
    params = params or SimParams()
    spec = _robot_spec(robot_spec)
    opt = spec.option
    opt.timestep = params.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.noslip_iterations = params.noslip_iterations
    mu, mu_t = float(friction_gripper), float(friction_table)
    g = robot_spec.gripper

    bodies = {b.name: b for b in spec.bodies}
    finger_bodies = tuple(robot_spec.links.fingers)
    base = bodies[robot_spec.links.base]
    R0, p0 = np.asarray(oMbase, float)[:3, :3], np.asarray(oMbase, float)[:3, 3]
    Rb = np.zeros(9)
    mujoco.mju_quat2Mat(Rb, np.asarray(base.quat, float))
    base.pos = R0 @ np.asarray(base.pos, float) + p0
    base.quat = _quat(R0 @ Rb.reshape(3, 3))

    finger_names: tuple[list[str], list[str]] = ([], [])
    for i, geom in enumerate(spec.geoms):
        geom.name = f"robot_geom{i}"
        side = finger_bodies.index(geom.parent.name) if geom.parent.name in finger_bodies else -1
        if side >= 0:  # the pads touch the object through explicit pairs only
            geom.contype, geom.conaffinity = 0, 0
            finger_names[side].append(geom.name)
        else:  # links touch the object, never each other nor the table
            geom.contype, geom.conaffinity = 1, 0
        geom.friction = [mu, 0.005, 0.0001]
    if not all(finger_names):
        raise RobotFileError(robot_spec.path, "urdf", f"collision geometry on {finger_bodies}",
                             [len(f) for f in finger_names])
    for eq in spec.equalities:  # the finger mimic
        eq.solref = [params.mimic_timeconst, 1.0]
    for j in spec.joints:
        if j.name in robot_spec.finger_joints:
            j.armature = params.finger_armature
    bodies[robot_spec.tcp_frame].add_site(name="tcp")

    world = spec.worldbody
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                   pos=[0, 0, float(table_height)], contype=0, conaffinity=0)
    M0 = np.asarray(oMobj0, float)
    body = world.add_body(name="object", pos=M0[:3, 3], quat=_quat(M0[:3, :3]))
    body.add_freejoint(name="object")
    body.add_geom(name="object", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=0.5 * np.asarray(extents, float), mass=float(mass), contype=0,
                  conaffinity=1, friction=[mu, 0.005, 0.0001])
    for name in finger_names[0] + finger_names[1]:
        spec.add_pair(geomname1=name, geomname2="object", condim=4,
                      friction=[mu, mu, mu * g.e_r, 0.0, 0.0])
    spec.add_pair(geomname1="table", geomname2="object", condim=3,
                  friction=[mu_t, mu_t, 0.0, 0.0, 0.0])

    # what the run records at every step, computed by MuJoCo: the TCP pose, and how many
    # contacts each finger has with the object
    spec.add_sensor(name="tcp_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="tcp")
    spec.add_sensor(name="tcp_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="tcp")
    for finger in finger_bodies:  # data "found", reduce "none", one value
        spec.add_sensor(name=f"{finger}_contacts", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY, objname=finger,
                        reftype=mujoco.mjtObj.mjOBJ_BODY, refname="object", intprm=[1, 0, 1])
    for j in robot_spec.arm_joints:
        act = spec.add_actuator(name=j, target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
    act = spec.add_actuator(name="gripper", target=robot_spec.finger_joints[0],
                            trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=params.finger_kp, kv=params.finger_kv)
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-2.0 * g.f_max, 2.0 * g.f_max]

    model = spec.compile()
    arm = list(robot_spec.arm_joints)
    fingers = [model.geom(n).id for n in finger_names[0]], [model.geom(n).id for n in finger_names[1]]
    sim = SimModel(
        model=model,
        arm_qpos=np.array([model.joint(j).qposadr[0] for j in arm]),
        arm_dof=np.array([model.joint(j).dofadr[0] for j in arm]),
        finger_qpos=np.array([model.joint(j).qposadr[0] for j in robot_spec.finger_joints]),
        object_qpos=int(model.joint("object").qposadr[0]),
        tcp_site=int(model.site("tcp").id),
        finger_geoms=(tuple(fingers[0]), tuple(fingers[1])),
        object_geom=int(model.geom("object").id),
        friction=(mu, mu_t),
        f_max=float(g.f_max),
        torque_limit=np.array([model.jnt_actfrcrange[model.joint(j).id, 1] for j in arm]),
    )
    logger.debug("MuJoCo model: nq=%d nv=%d ngeom=%d npair=%d", model.nq, model.nv,
                 model.ngeom, model.npair)
    return sim
