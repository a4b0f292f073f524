"""Robot models from a robot file's URDF and SRDF through Pinocchio (the Panda of
example-robot-data, the FR3 of franka_description in ``robots/fr3/``).

Builds the kinematic model, the visual and collision geometry models (coal),
removes the self-collision pairs the SRDF disables, and places the base in the
world. Models are cached per (robot file, base placement): loading the URDF
and meshes costs about 0.1 s and must not be repeated on a hot path.
"""

from __future__ import annotations

import functools
import logging
import sysconfig
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from ..exceptions import RobotFileError
from ..plan.parse import RobotSpec

logger = logging.getLogger(__name__)


def share_dir() -> Path:
    """The ``share`` folder holding example-robot-data (inside ``cmeel.prefix``).

    Raises:
        RobotFileError: When example-robot-data is not installed.
    """
    candidates = [Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share"]
    candidates += [Path(p) / "cmeel.prefix" / "share" for p in _site_dirs()]
    for c in candidates:
        if (c / "example-robot-data").is_dir():
            return c
    raise RobotFileError(
        "example-robot-data", "", "package example-robot-data installed (pip install example-robot-data)"
    )


def robot_files(spec: RobotSpec) -> tuple[Path, Path, Path]:
    """The URDF, the SRDF and the folder their ``package://`` and relative mesh paths
    resolve in: example-robot-data's ``share`` folder, or the robot file's own folder
    (robot file ``files: robot-file``).

    Raises:
        RobotFileError: A file is missing.
    """
    root = share_dir() if spec.files_root is None else Path(spec.files_root)
    urdf, srdf = root / spec.urdf, root / spec.srdf
    for p, key in ((urdf, "urdf"), (srdf, "srdf")):
        if not p.is_file():
            raise RobotFileError(spec.path, key, f"a file inside {root}", str(p))
    return urdf, srdf, root


def _site_dirs() -> list[str]:
    import site

    dirs = list(getattr(site, "getsitepackages", lambda: [])())
    return dirs


@dataclass(frozen=True, eq=False)
class Robot:
    """A loaded robot.

    Attributes:
        spec: The robot description it was built from.
        model: Pinocchio model (arm and finger joints), base already placed in the world.
        collision_model: Collision geometry with the SRDF's disabled pairs removed.
        tcp_frame_id: Frame id of the TCP.
        hand_frame_id: Frame id of the hand.
        arm_q_idx: Indices of the arm joints in ``q``.
        arm_v_idx: Indices of the arm joints in ``v``.
        finger_q_idx: Indices of the finger joints in ``q``.
        oMbase: Base placement in the world (4x4).
        q_min, q_max, v_max, a_max, j_max: Arm limits (7,).
    """

    spec: RobotSpec
    model: pin.Model
    collision_model: pin.GeometryModel
    tcp_frame_id: int
    hand_frame_id: int
    arm_q_idx: np.ndarray
    arm_v_idx: np.ndarray
    finger_q_idx: np.ndarray
    oMbase: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry (meshes), loaded on first use: it costs about 1 s and only views need it."""
        return _load_visual(self.spec, tuple(np.round(self.oMbase, 12).ravel().tolist()))

    @property
    def arm_joint_names(self) -> tuple[str, ...]:
        return self.spec.arm_joints

    def full_q(self, q_arm: np.ndarray, opening: float) -> np.ndarray:
        """Full configuration from the 7 arm joints and the finger opening (m, both fingers)."""
        q = pin.neutral(self.model)
        q[self.arm_q_idx] = q_arm
        q[self.finger_q_idx] = 0.5 * float(np.clip(opening, 0.0, self.spec.gripper.max_opening))
        return q

    def tcp_pose(self, q_arm: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """World placement of the TCP (4x4) at arm configuration ``q_arm``."""
        data = data or self.model.createData()
        q = self.full_q(q_arm, 0.0)
        pin.forwardKinematics(self.model, data, q)
        return pin.updateFramePlacement(self.model, data, self.tcp_frame_id).homogeneous


def _place_base(model: pin.Model, geoms: list[pin.GeometryModel], oMbase: pin.SE3) -> None:
    """Move everything attached to the universe by ``oMbase``."""
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = oMbase * model.jointPlacements[j]
    for f in model.frames:
        if f.parentJoint == 0 and f.name != "universe":
            f.placement = oMbase * f.placement
    for gm in geoms:
        for g in gm.geometryObjects:
            if g.parentJoint == 0:
                g.placement = oMbase * g.placement


@functools.lru_cache(maxsize=8)
def _load_cached(spec: RobotSpec, base_key: tuple[float, ...]) -> Robot:
    oMbase = np.array(base_key, dtype=float).reshape(4, 4)
    urdf, srdf, share = robot_files(spec)
    model = pin.buildModelFromUrdf(str(urdf))
    collision_model = pin.buildGeomFromUrdf(
        model, str(urdf), pin.GeometryType.COLLISION,
        package_dirs=[str(share), str(Path(urdf).parent)]
    )
    _place_base(model, [collision_model], pin.SE3(oMbase))
    collision_model.addAllCollisionPairs()
    pin.removeCollisionPairs(model, collision_model, str(srdf))
    names = list(model.names)
    missing = [j for j in spec.arm_joints + spec.finger_joints if j not in names]
    if missing:
        raise RobotFileError(spec.path, "arm_joints", f"joint names in {names[1:]}", missing)
    named = [("tcp_frame", spec.tcp_frame), ("hand_frame", spec.hand_frame)]
    if spec.links is not None:
        lk = spec.links
        named += [("links.base", lk.base), ("links.shoulder", lk.shoulder),
                  ("links.flange", lk.flange)]
        named += [("links.held", n) for n in lk.held] + [("links.fingers", n) for n in lk.fingers]
    for key, frame in named:
        if not model.existFrame(frame):
            raise RobotFileError(
                spec.path, key, f"a frame in {[f.name for f in model.frames]}", frame
            )
    arm_q = np.array([model.idx_qs[model.getJointId(j)] for j in spec.arm_joints])
    arm_v = np.array([model.idx_vs[model.getJointId(j)] for j in spec.arm_joints])
    fing_q = np.array([model.idx_qs[model.getJointId(j)] for j in spec.finger_joints])
    # The robot file's limits are authoritative (Franka's published values).
    model.lowerPositionLimit[arm_q] = spec.q_min
    model.upperPositionLimit[arm_q] = spec.q_max
    logger.debug("loaded %s: nq=%d, %d collision pairs", spec.name, model.nq,
                 len(collision_model.collisionPairs))
    return Robot(
        spec=spec,
        model=model,
        collision_model=collision_model,
        tcp_frame_id=model.getFrameId(spec.tcp_frame),
        hand_frame_id=model.getFrameId(spec.hand_frame),
        arm_q_idx=arm_q,
        arm_v_idx=arm_v,
        finger_q_idx=fing_q,
        oMbase=oMbase,
        q_min=np.array(spec.q_min),
        q_max=np.array(spec.q_max),
        v_max=np.array(spec.v_max),
        a_max=np.array(spec.a_max),
        j_max=np.array(spec.j_max),
    )


@functools.lru_cache(maxsize=8)
def _load_visual(spec: RobotSpec, base_key: tuple[float, ...]) -> pin.GeometryModel:
    urdf_path, _, share = robot_files(spec)
    urdf = str(urdf_path)
    model = pin.buildModelFromUrdf(urdf)
    visual = pin.buildGeomFromUrdf(model, urdf, pin.GeometryType.VISUAL,
                                   package_dirs=[str(share), str(Path(urdf).parent)])
    _place_base(model, [visual], pin.SE3(np.array(base_key, dtype=float).reshape(4, 4)))
    return visual


def load_robot(spec: RobotSpec, oMbase: np.ndarray | None = None) -> Robot:
    """Load (or fetch from the cache) the robot of ``spec`` with its base at ``oMbase``.

    Args:
        spec: Robot description.
        oMbase: Base placement in the world (4x4); default: ``spec.base``.

    Returns:
        The robot. Callers must not mutate its models (they are shared); copy them
        (``pin.GeometryModel(robot.collision_model)``) before adding geometry.
    """
    M = spec.base.matrix() if oMbase is None else np.asarray(oMbase, dtype=float)
    return _load_cached(spec, tuple(np.round(M, 12).ravel().tolist()))
