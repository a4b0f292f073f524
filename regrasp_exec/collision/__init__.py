"""The collision stage: the coal scene and the checks of joint paths in it.

Takes: the ``Robot``, the table, the object (points or box) and its poses. Gives: the scene
(``collision_scene``), paths densified to the check's resolution (``densify``), swept bounds of
a joint step (``swept_reach``) and ``check_path`` / ``config_checker`` with a
``CollisionReport`` (``check``); the obstacles are in the scene. The plan's own object motion
against the obstacles (``object_sweep``: a certificate where it runs into one), and the
report's clearance of a timed trajectory to them (``clearance``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "collision_scene": (
        "OBJECT_NAME", "TABLE_NAME", "CollisionScene", "base_overlap", "build_scene",
        "link_overlaps", "obstacle_name", "points_near_links"
    ),
    "object_sweep": ("SWEEP_RESOLUTION_M", "SWEEP_TOL_M", "SweepHit", "object_sweep_hit"),
    "clearance": ("CLEARANCE_STRIDE", "obstacle_clearances"),
    "densify": (
        "MAX_STEP_JOINT", "MAX_STEP_M", "MAX_STEP_RAD", "densify", "interp_poses", "pose_steps",
        "rot_angle", "tcp_poses"
    ),
    "swept_reach": ("held_reach", "link_reach"),
    "check": ("CollisionReport", "check_path", "config_checker"),
})
