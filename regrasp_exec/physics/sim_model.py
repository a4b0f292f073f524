"""The MuJoCo model of a planned run: the robot, the table and the object.

Built at run time from what the project already has, nothing is downloaded:

- the robot file's URDF (the Panda of example-robot-data, its ``package://`` paths
  resolved to the installed share folder; the FR3's relative mesh paths to its folder;
  the base and finger bodies named by the robot file's ``links``): 9 joints with their
  limits and effort limits (87 / 12 N m), the arm's STL collision meshes, the finger
  boxes, and the finger mimic as a joint equality (the Franka hand's fingers are
  coupled). The ``.dae`` visuals are skipped;
- the table: the plane ``z = table_height`` (moved by ``SimParams.table_offset``);
- the obstacles (``report.json`` ``scene.obstacles``, :func:`add_obstacles`): static geoms
  of the world (boxes, cylinders; meshes and camera hulls as MuJoCo meshes, which collide
  as their convex hulls) that the links, the fingers and the object touch, each with a
  contact sensor (:mod:`regrasp_exec.physics.simulate` fails a run that touches one with
  cause ``obstacle``);
- the object: a free body, the bounding box of the plan (a cylinder's or a cloud's box,
  as the metric models it), with the plan's mass (times ``mass_scale``) and the inertia
  of a uniform box, its centre of mass at the box centre (plus ``com_offset``).

The contacts are the hand's, not the grasp metric's (:class:`ContactParams`): each
finger touches the object through one soft contact at the centre of its rubber pad
(``gripper.pad_width`` x ``gripper.pad_length`` of the robot file), ``condim 6``:
Coulomb friction ``mu`` (``environment.friction.gripper``, or ``--sim-friction``), a
torsional coefficient ``mu * r_pad`` (``r_pad``: the mean distance of the pad's area
from its centre, the lever of uniform pressure: 6.9 mm for 17.5 x 18.5 mm) and a rolling
coefficient of a sixth of the pad's size (the middle-third rule: the largest moment the
pad carries with its whole face still pressed). Nothing comes from the metric's ``e_r``
or ``sigma``. The finger's other boxes touch the object too (plain contacts: an
object pressed against the finger's side). Object / table contacts have ``condim 3``
and ``environment.friction.table``. The arm's links and the fingers collide with the
table and the object (not with each other; the first link, mounted at the base, not with
the table either). ``noslip`` iterations remove the creep of
MuJoCo's soft friction, which would otherwise let a held object drift by several
millimetres over a few seconds.

Actuators: a motor per arm joint (the torques come from :mod:`.simulate`'s computed-torque
loop, clamped by MuJoCo to the effort limits) and one force-limited position actuator on
the first finger joint: through the mimic equality, its force ``2 F`` squeezes with the
grasp force ``F`` per finger (``gripper.grasp_force`` of the robot file, what the
execution commands).
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from ..exceptions import RobotFileError
from ..kinematics.robots import robot_files

logger = logging.getLogger(__name__)

__all__ = ["ContactParams", "SimModel", "SimParams", "build_model", "contact_params"]

#: End-pose tolerance (m, rad) of a segment by kind, and for any other kind.
END_TOL = {"pivot": (0.010, math.radians(5.0)), "slide": (0.010, math.radians(3.0)),
           "pickup": (0.010, math.radians(5.0)), "pour": (0.015, math.radians(5.0))}
END_TOL_OTHER = (0.010, math.radians(5.0))


@dataclass(frozen=True)
class SimParams:
    """Settings of the physics check (every one is recorded in ``simulation.params``).

    Attributes:
        timestep: Simulation step (s); the trajectory's 1 kHz.
        gripper_friction: Overrides the plan's gripper friction (``--sim-friction``).
        torsion: Overrides the pads' torsional coefficient (m; default ``mu * r_pad``).
        grasp_force: Overrides the finger force (N per finger; default the robot file's).
        mass_scale: The object's mass times this.
        com_offset: (3,) the object's centre of mass moved this far from the box centre
            (m, object frame).
        table_offset: The table (and the object resting on it) this much higher (m)
            than the plan says.
        solver: MuJoCo solver (``Newton``, ``CG`` or ``PGS``).
        iterations: Solver iterations.
        noslip_iterations: MuJoCo noslip post-solver iterations.
        joint_bandwidth: Natural frequency of the computed-torque loop (rad/s).
        finger_kp, finger_kv: Finger position gains (N/m, N s/m).
        finger_armature: Reflected inertia of each finger drive (kg).
        mimic_timeconst: Time constant of the finger coupling (s).
        pad_timeconst, table_timeconst: Time constant (s) of the finger / object and the
            object / table contacts (MuJoCo ``solref``): 4 ms, twice the 2-step stability
            bound of the 1 ms step. MuJoCo's default 20 ms lets a 30 N squeeze sink each pad
            4.5 mm into the object (measured on ``cheezit_pivot3``), far softer than a
            rubber pad on a box; 4 ms: 0.35 mm.
        slip_tol_m, slip_tol_rad: More motion than these of the object in the hand while
            carried is a slip (the size that changes a grasp: a sixth of the pad).
        rest_tol_m, rest_tol_rad: Not held, the object stays within these of its plan.
        end_tol: Per segment kind, (m, rad) within which a segment ends on its planned
            pose (:data:`END_TOL`; other kinds :data:`END_TOL_OTHER`).
        contact_loss_s: A finger without contact for this long while carrying has lost it.
        robot_contact_n: A robot link or finger pressing on the table with more than
            this (N) touches it.
    """

    timestep: float = 0.001
    gripper_friction: float | None = None
    torsion: float | None = None
    grasp_force: float | None = None
    mass_scale: float = 1.0
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    table_offset: float = 0.0
    solver: str = "Newton"
    iterations: int = 100
    noslip_iterations: int = 5
    joint_bandwidth: float = 200.0
    finger_kp: float = 1.0e5
    finger_kv: float = 50.0
    finger_armature: float = 0.05
    mimic_timeconst: float = 0.002
    pad_timeconst: float = 0.004
    table_timeconst: float = 0.004
    slip_tol_m: float = 0.003
    slip_tol_rad: float = math.radians(2.0)
    rest_tol_m: float = 0.010
    rest_tol_rad: float = math.radians(5.0)
    end_tol: dict = field(default_factory=lambda: dict(END_TOL))
    contact_loss_s: float = 0.05
    robot_contact_n: float = 1.0

    def end_tolerance(self, kind: str) -> tuple[float, float]:
        """(m, rad) end-pose tolerance of a segment of this kind."""
        return tuple(self.end_tol.get(kind, END_TOL_OTHER))


@dataclass(frozen=True)
class ContactParams:
    """The simulated hand's contact (per finger pad) and the forces.

    Attributes:
        mu: Sliding friction of the pads (Coulomb).
        torsion: Torsional coefficient (m): ``|mz| <= torsion fz``.
        rolling: Rolling coefficient (m).
        pad_size: (width, length) of a pad (m).
        grasp_force: Normal force of each finger (N).
        mu_table: Object / table friction.
    """

    mu: float
    torsion: float
    rolling: float
    pad_size: tuple[float, float]
    grasp_force: float
    mu_table: float


def contact_params(gripper, mu: float, mu_table: float, params: SimParams) -> ContactParams:
    """The contact parameters of a run from the robot file's hand and the plan's friction."""
    w, ln = float(gripper.pad_width), float(gripper.pad_length)
    torsion = mu * gripper.pad_radius if params.torsion is None else float(params.torsion)
    force = float(gripper.grasp_force if params.grasp_force is None else params.grasp_force)
    return ContactParams(mu=float(mu), torsion=torsion, rolling=min(w, ln) / 6.0,
                         pad_size=(w, ln), grasp_force=force, mu_table=float(mu_table))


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
        table_geom: Geom id of the table.
        robot_bodies: Body ids of the robot (links and fingers).
        contact: The contact parameters simulated.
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
    table_geom: int
    robot_bodies: frozenset
    contact: ContactParams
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


def _pad_of(spec_geoms) -> int:
    """Index (in the finger's geoms) of the box whose face is the pad: the one furthest
    along the finger (the rubber tip)."""
    return int(np.argmax([float(g.pos[2]) if g.type == mujoco.mjtGeom.mjGEOM_BOX else -np.inf
                          for g in spec_geoms]))


def add_obstacles(spec: mujoco.MjSpec, obstacles, mu: float) -> None:
    """Static geoms ``obstacle<i>`` in the world, one per ``scene.obstacles`` entry: a box,
    a cylinder (its axis along its z), (mesh, camera hull) a MuJoCo mesh of its vertices, or
    (the camera's stray octree) a body of one box per occupied cell.
    The links and the fingers touch them as they touch the table (conaffinity 3), and so
    does the object (contype 1)."""
    for i, ob in enumerate(obstacles):
        pose = ob["pose"]
        from ..plan.plan_types import rpy_to_matrix

        R = rpy_to_matrix(tuple(np.radians(pose.get("rpy_deg", [0.0, 0.0, 0.0]))))
        kw = dict(name=f"obstacle{i}", pos=np.asarray(pose["xyz"], float), quat=_quat(R),
                  contype=1, conaffinity=3, friction=[mu, 0.005, 0.0001])
        if ob["kind"] == "box":
            spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX,
                                    size=0.5 * np.asarray(ob["size"], float), **kw)
        elif ob["kind"] == "cylinder":
            r, h = (float(v) for v in ob["size"])
            spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[r, 0.5 * h, 0],
                                    **kw)
        elif ob["kind"] == "octree":  # one box per occupied cell (a MuJoCo mesh is convex)
            body = spec.worldbody.add_body(name=f"obstacle{i}", pos=kw.pop("pos"),
                                           quat=kw.pop("quat"))
            kw.pop("name")
            for k, (x, y, z, side) in enumerate(np.asarray(ob["cells"], float)):
                body.add_geom(name=f"obstacle{i}_cell{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                              pos=[x, y, z], size=[0.5 * side] * 3, **kw)
        else:
            if ob["kind"] == "mesh":
                from ..perception.obstacles import read_mesh

                V, _ = read_mesh(Path(ob["mesh"]), float(ob.get("scale", 1.0)), ob["mesh"],
                                 ob["source"])
            else:
                V = np.asarray(ob["vertices"], float)
            spec.add_mesh(name=f"obstacle{i}_mesh", uservert=V.ravel().tolist())
            spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH,
                                    meshname=f"obstacle{i}_mesh", **kw)


def build_model(robot_spec, oMbase: np.ndarray, table_height: float, extents, oMobj0: np.ndarray,
                mass: float, friction_gripper: float, friction_table: float,
                params: SimParams | None = None, obstacles=()) -> SimModel:
    """Build and compile the model of a run.

    Args:
        robot_spec: The robot (:class:`regrasp_exec.plan.RobotSpec`).
        oMbase: Robot base in the world (4x4).
        table_height: The table plane (m), as planned.
        extents: (3,) the object's bounding box (m).
        oMobj0: The object's initial pose (4x4, box centre), as planned.
        mass: Object mass (kg), as planned.
        friction_gripper, friction_table: Coulomb coefficients (the plan's, or an override).
        params: Settings (and the varied quantities of a sensitivity run).
        obstacles: ``report.json`` ``scene.obstacles`` entries (:func:`add_obstacles`).
    """
    params = params or SimParams()
    cp = contact_params(robot_spec.gripper, friction_gripper, friction_table, params)
    spec = _robot_spec(robot_spec)
    opt = spec.option
    opt.timestep = params.timestep
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{params.solver.upper()}")
    opt.iterations = int(params.iterations)
    opt.noslip_iterations = params.noslip_iterations

    bodies = {b.name: b for b in spec.bodies}
    finger_bodies = tuple(robot_spec.links.fingers)
    base = bodies[robot_spec.links.base]
    R0, p0 = np.asarray(oMbase, float)[:3, :3], np.asarray(oMbase, float)[:3, 3]
    Rb = np.zeros(9)
    mujoco.mju_quat2Mat(Rb, np.asarray(base.quat, float))
    base.pos = R0 @ np.asarray(base.pos, float) + p0
    base.quat = _quat(R0 @ Rb.reshape(3, 3))

    # contype / conaffinity: links 1 / 0, fingers 2 / 0 (their pads touch the object through
    # explicit pairs only), table 0 / 3 (links and fingers), object 0 / 1 (links)
    finger_names: tuple[list[str], list[str]] = ([], [])
    for i, geom in enumerate(spec.geoms):
        geom.name = f"robot_geom{i}"
        side = finger_bodies.index(geom.parent.name) if geom.parent.name in finger_bodies else -1
        if side >= 0:
            geom.contype, geom.conaffinity = 2, 0
            finger_names[side].append(geom.name)
        else:
            geom.contype, geom.conaffinity = 1, 0
        geom.condim = 3
        geom.friction = [cp.mu, 0.0, 0.0]
    if not all(finger_names):
        raise RobotFileError(robot_spec.path, "urdf", f"collision geometry on {finger_bodies}",
                             [len(f) for f in finger_names])
    for eq in spec.equalities:  # the finger mimic
        eq.solref = [params.mimic_timeconst, 1.0]
    for j in spec.joints:
        if j.name in robot_spec.finger_joints:
            j.armature = params.finger_armature
            # the URDF's finger effort (100 N) would cap the squeeze below 2 F; the
            # actuator's force range is the hand's limit
            j.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    bodies[robot_spec.tcp_frame].add_site(name="tcp")

    # one soft contact per pad: a sphere inside the rubber tip box whose pole is the
    # centre of the pad's face (its radius the box's half thickness)
    pad_names = []
    for side, finger in enumerate(finger_bodies):
        geoms = [g for g in spec.geoms if g.parent.name == finger]
        tip = geoms[_pad_of(geoms)]
        r = float(tip.size[1])  # MuJoCo box sizes are half sizes
        finger_names[side].remove(tip.name)  # it touches the table, the object the sphere
        name = f"pad_{side}"
        bodies[finger].add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[r, 0, 0],
                                pos=np.asarray(tip.pos, float), contype=0, conaffinity=0,
                                mass=0.0, group=3)
        pad_names.append(name)
        finger_names[side].append(name)

    world = spec.worldbody
    table_z = float(table_height) + float(params.table_offset)
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1],
                   pos=[0, 0, table_z], contype=0, conaffinity=3, friction=[cp.mu_table, 0, 0])
    M0 = np.asarray(oMobj0, float).copy()
    M0[2, 3] += float(params.table_offset)
    ext = np.asarray(extents, float)
    m_obj = float(mass) * float(params.mass_scale)
    body = world.add_body(name="object", pos=M0[:3, 3], quat=_quat(M0[:3, :3]))
    body.explicitinertial = True
    body.mass = m_obj
    body.ipos = np.asarray(params.com_offset, float)
    body.inertia = m_obj / 12.0 * np.array([ext[1] ** 2 + ext[2] ** 2, ext[0] ** 2 + ext[2] ** 2,
                                            ext[0] ** 2 + ext[1] ** 2])
    body.add_freejoint(name="object")
    body.add_geom(name="object", type=mujoco.mjtGeom.mjGEOM_BOX, size=0.5 * ext, contype=0,
                  conaffinity=1, condim=3, friction=[cp.mu, 0.0, 0.0])
    for name in finger_names[0] + finger_names[1]:
        if name in pad_names:
            pair = spec.add_pair(geomname1=name, geomname2="object", condim=6,
                                 friction=[cp.mu, cp.mu, cp.torsion, cp.rolling, cp.rolling])
        else:  # the finger's boxes: its sides and back (not its pad face, the sphere's)
            pair = spec.add_pair(geomname1=name, geomname2="object", condim=3,
                                 friction=[cp.mu, cp.mu, 0.0, 0.0, 0.0])
        pair.solref = [params.pad_timeconst, 1.0]
    pair = spec.add_pair(geomname1="table", geomname2="object", condim=3,
                         friction=[cp.mu_table, cp.mu_table, 0.0, 0.0, 0.0])
    pair.solref = [params.table_timeconst, 1.0]
    add_obstacles(spec, obstacles, cp.mu)

    # what the run records at every step, computed by MuJoCo: the TCP pose, how many
    # contacts each finger has with the object, and the robot's contact with the table
    spec.add_sensor(name="tcp_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="tcp")
    spec.add_sensor(name="tcp_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="tcp")
    for finger in finger_bodies:  # data "found", reduce "none", one value
        spec.add_sensor(name=f"{finger}_contacts", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY, objname=finger,
                        reftype=mujoco.mjtObj.mjOBJ_BODY, refname="object", intprm=[1, 0, 1])
    first = _first_link(spec)
    # the first link turns about the base's vertical axis, at the base: it touches a table
    # above the base (a real scan's, 18 cm up) all the time, as mounted, never otherwise
    spec.add_exclude(bodyname1="world", bodyname2=first)
    spec.add_sensor(name="robot_table", type=mujoco.mjtSensor.mjSENS_CONTACT,  # found, net force
                    objtype=mujoco.mjtObj.mjOBJ_XBODY, objname=first,
                    reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="table", intprm=[3, 3, 1])
    for i, ob in enumerate(obstacles):  # after the finger sensors: see simulate.obstacle_contact
        cells = ob.get("kind") == "octree"  # a body of boxes, not one geom
        spec.add_sensor(name=f"obstacle{i}_contacts", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY if cells else mujoco.mjtObj.mjOBJ_GEOM,
                        objname=f"obstacle{i}", intprm=[1, 0, 1])
    for j in robot_spec.arm_joints:
        act = spec.add_actuator(name=j, target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
    act = spec.add_actuator(name="gripper", target=robot_spec.finger_joints[0],
                            trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=params.finger_kp, kv=params.finger_kv)
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    act.forcerange = [-2.0 * cp.grasp_force, 2.0 * cp.grasp_force]

    model = spec.compile()
    arm = list(robot_spec.arm_joints)
    fingers = [model.geom(n).id for n in finger_names[0]], [model.geom(n).id for n in finger_names[1]]
    root = model.body(first).id
    robot = frozenset(b for b in range(model.nbody)
                      if b == root or _descends(model, b, root))
    sim = SimModel(
        model=model,
        arm_qpos=np.array([model.joint(j).qposadr[0] for j in arm]),
        arm_dof=np.array([model.joint(j).dofadr[0] for j in arm]),
        finger_qpos=np.array([model.joint(j).qposadr[0] for j in robot_spec.finger_joints]),
        object_qpos=int(model.joint("object").qposadr[0]),
        tcp_site=int(model.site("tcp").id),
        finger_geoms=(tuple(fingers[0]), tuple(fingers[1])),
        object_geom=int(model.geom("object").id),
        table_geom=int(model.geom("table").id),
        robot_bodies=robot,
        contact=cp,
        torque_limit=np.array([model.jnt_actfrcrange[model.joint(j).id, 1] for j in arm]),
    )
    logger.debug("MuJoCo model: nq=%d nv=%d ngeom=%d npair=%d", model.nq, model.nv,
                 model.ngeom, model.npair)
    return sim


def _first_link(spec: mujoco.MjSpec) -> str:
    """Name of the robot's first moving body (the child of its fixed base)."""
    for b in spec.bodies:
        if b.name != "world" and b.joints and b.name != "object":
            return b.name
    raise ValueError("the robot has no moving link")


def _descends(model: mujoco.MjModel, b: int, root: int) -> bool:
    while b > 0:
        if b == root:
            return True
        b = int(model.body_parentid[b])
    return False
