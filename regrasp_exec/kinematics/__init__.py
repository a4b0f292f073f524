"""The kinematics stage: the robot model and inverse kinematics.

Takes: a ``RobotSpec``. Gives: ``Robot`` (Pinocchio model, TCP frame, limits: ``robots``), the
damped least-squares step with joint limits (``ik_step``), single-pose IK (``ik``), tracked IK
along a TCP path (``ik_path``), the batched closing-axis IK of the reach screen (``axis_ik``),
the batched pose IK of the carry's fresh solves (``ik_batch``), walks along the arm's
self-motion (``self_motion``) and proofs that no configuration within the elbow's and the
wrist's limits holds a pose (``reach_proof``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "robots": ("share_dir", "robot_files", "Robot", "load_robot"),
    "ik_step": (
        "DEFAULT_SETTINGS", "ArmKinematics", "IKSettings", "as_se3", "classify_failure",
        "joint_margins", "reach_bound", "smallest_singular_value", "svd_thin"
    ),
    "ik": ("IKSolution", "PathTracking", "solve_pose", "solve_pose_all"),
    "ik_path": ("plan_path", "track_path"),
    "axis_ik": (
        "AXIS_TOL", "POS_TOL", "ArmChain", "AxisSolution", "arm_chain", "chain_fk", "solve_axis",
        "solve_axis_batch"
    ),
    "ik_batch": ("BatchKinematics", "BatchSolve", "solve_batch"),
    "reach_proof": ("ReachProof", "pose_slack", "prove_unreachable"),
})
