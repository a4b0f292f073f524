"""The execution stage: a run's motion sent to a real robot.

Takes: a run's output directory. Gives: the run cut where the arm rests for the gripper
(``steps``); the ROS 2 export, one ``JointTrajectory`` per stretch of arm motion and
``franka_msgs`` gripper goals, or the 1 kHz samples as CSV (``export``); and the run on a
Franka arm and hand through franky, measured (``execute``, ``franka``: the connection).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "steps": ("DT", "GRASP_EPSILON_M", "ArmStretch", "FingerMove", "GripperStep", "RunSteps",
              "derivatives", "run_steps"),
    "export": ("FORMATS", "export_csv", "export_dir", "export_ros2", "load_run", "read_csv",
               "read_ros2"),
    "franka": ("FrankaLink", "RobotLinkError", "TrackParams", "connect"),
    "execute": ("ExecParams", "ExecutionResult", "execute", "execute_dir"),
})
