"""The grasp stage: concrete hand poses from a group's contact pairs, and which of them the arm
can reach.

Takes: a group's intersection of regions (contact pairs), the ``Robot``, the segments. Gives:
the TCP frames and approaches of a contact pair (``approach_geometry``), the ranked grasps of a
group (``grasp_poses``), the hand-against-table check (``hand_check``), the TCP path of a grasp
along the screws (``grasp_order``), the batched reach screen (``reach``), the approach angle as a
continuous choice (``free_angle``; its bins and the geometry rigid with the TCP as sinusoids of it:
``angle_bins``; the bins the cell's obstacles rule out: ``obstacle_bins``) and the screen of a group's grasps before they are planned (``grasp_screen``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "approach_geometry": (
        "APPROACH_STEP_DEG", "FINGER_HALF_WIDTH", "MAX_APPROACH_UP", "READY_ROTATION",
        "TABLE_CLEARANCE", "ApproachGeometry", "approach_angles", "approach_checks",
        "approach_depth", "approach_geometry", "body_grasps", "closing_sign", "passes"
    ),
    "grasp_poses": (
        "TILT_PENALTY", "GraspCandidate", "explain_ungraspable", "grasp_candidates", "grasp_from_pose",
        "graspable_mask", "neighbour_fraction", "reachable_by_fingers"
    ),
    "hand_check": (
        "HAND_SLACK_M", "hand_pairs", "hand_path_hit", "hand_points", "rigid_with_tcp",
        "tcp_placements"
    ),
    "grasp_order": ("order_for_robot", "screw_tcp_path", "spread", "with_flips"),
    "torsion": ("HOLD_SHARE", "prefer_holding", "table_torques", "torsion_capacity",
                "torsion_demand", "torsion_demands"),
    "reach": (
        "follow_grasps", "hand_clears_table", "reachable_cells", "reachable_poses",
        "rotation_error", "screen_seeds", "unreachable_certificate"
    ),
    "angle_bins": ("SLACK", "STEP_DEG", "bin_angles", "pair_frames", "rigid_points", "sinusoids"),
    "obstacle_bins": ("obstacle_admissible",),
    "free_angle": (
        "FreeFollow", "Leads", "TableBox", "follow_free_angle", "free_angle_leads",
        "grasp_pose", "lead_poses", "palm_admissible", "solve_free_angle", "table_admissible"
    ),
    "grasp_screen": (
        "EXIT_WAYS", "SCREEN_FRACTIONS", "STRONG_ITERATIONS", "STRONG_SEEDS", "ScreenResult",
        "exit_pose", "screen_grasps"
    ),
})
