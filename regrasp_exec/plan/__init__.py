"""The plan stage: a plan skeleton YAML in, the validated frozen ``Plan`` out, and the object's
motion as constant screws.

Takes: a plan file (YAML, ``safe_load``), a robot file under ``robots/``, a demonstration CSV
(``segmentation``). Gives: ``Plan`` / ``RobotSpec`` (``parse``, ``plan_types``, ``robot_file``,
``yaml_input``), the poses g1..gk and one ``Segment`` per motion (``screws``), ScLERP paths
(``sclerp``), constant-screw segments of a demonstration (``segmentation``).
Errors: ``PlanError`` (file, key path, what is expected).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "plan_types": (
        "MOTION_KINDS", "SHAPES", "EDGES", "rpy_to_matrix", "matrix_to_rpy", "PoseSpec",
        "ScanSpec", "CropSpec", "DepthImageSpec", "ObjectSpec", "Friction", "ObstacleSpec", "Environment",
        "Thresholds", "Motion", "GripperSpec", "RobotLinks", "RobotSpec", "Plan"
    ),
    "yaml_input": ("join_key", "Checker", "suggest", "read_yaml", "DuplicateKey", "StrictLoader"),
    "robot_file": (
        "ROBOT_KEYS", "LIMIT_KEYS", "GRIPPER_KEYS", "ROBOTS_DIR", "load_robot_spec",
        "available_robots"
    ),
    "parse": ("CLOUD_EXTENSIONS", "MESH_EXTENSIONS", "load_plan", "parse_plan"),
    "screws": (
        "Screw", "Segment", "box_vertices", "exp_se3", "log_se3", "plan_segments",
        "screw_displace", "screw_from_poses", "screw_from_twist", "screw_twist"
    ),
    "sclerp": (
        "from_dual_quaternion", "sclerp", "sclerp_path", "sclerp_steps", "to_dual_quaternion"
    ),
    "segmentation": ("Demo", "Segmentation", "load_demo", "segment_poses", "segment_demo_to_plan"),
})
