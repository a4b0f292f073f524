"""The execution stage: a run's motion sent to a real robot.

Takes: a run's output directory. Gives: ROS 2 ``JointTrajectory`` YAML per phase with the gripper
commands, or the 1 kHz samples as CSV (``export``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "export": ("FORMATS", "export_csv", "export_dir", "export_ros2", "read_csv", "read_ros2"),
})
