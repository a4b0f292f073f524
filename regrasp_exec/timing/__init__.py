"""The timing stage: time laws along joint paths within velocity, acceleration and jerk limits.

Takes: joint paths and the robot's limits. Gives: ``Trajectory`` (``trajectory``), the
TOPP-RA-style time-optimal law (``topp``) with its path geometry (``path_geometry``),
``retime_path`` and point-to-point moves (``retiming``, ruckig; ``ruckig_law`` kept for
comparison), the motion's ``Phase``s (``phases``), their time laws (``phase_timing``), the
finger schedules (``fingers``), the timed transits (``transit_timing``) and the
inverse-dynamics torque bound every time law keeps (``torque``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "topp": ("CubicPath", "Profile", "TimeLaw", "time_optimal", "topp_grid"),
    "path_geometry": ("PathGeometry", "blended_polyline", "polyline_distance", "simplify"),
    "trajectory": ("Trajectory",),
    "torque": ("TORQUE_SHARE", "Payload", "TorqueBound", "torque_bound"),
    "ruckig_law": (),
    "retiming": ("CORNER_RAD", "corners", "retime_path", "retime_point_to_point"),
    "phases": (
        "CLOSE_FROM_M", "OPEN_MARGIN_M", "clearance_reports", "coverage_label",
        "limit_fraction_peaks", "MotionResult", "Phase", "concat_phases", "failure_dict",
        "fk_tcp", "make_phase", "path_error"
    ),
    "phase_timing": ("retimed_duration", "retimed_p2p", "retimed_path", "screw_breaks",
                     "static_phase"),
    "fingers": (
        "OPEN_FIRST_M", "FingerSchedule", "finger_plans", "move_seconds", "reachable_opening"
    ),
    "transit_timing": ("BLEND_TOLERANCES", "ENTRY_RAD", "Lead", "retimed_transit"),
})
