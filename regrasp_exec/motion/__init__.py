"""The motion stage: joint paths for the carry and the transits, and the certificates of
infeasibility.

Takes: TCP paths, the ``Robot``, a collision checker. Gives: the carry's joint path through its
layered IK graph (``carry``), kinks smoothed and the path relaxed in the self-motion
(``smoothing``, ``relax``), transits (straight line, via points, OMPL RRT-Connect:
``transit``), the 5-D relaxation certificate (``certify``) and the certificate of a failed
group (``certificates``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "certify": ("Certificate", "certify_task"),
    "carry": ("CarrySettings", "plan_carry"),
    "smoothing": (
        "KINK_RAD", "kinks", "polish", "smooth_path", "smooth_self_motion", "turn_angles"
    ),
    "relax": ("relax_path", "relax_self_motion"),
    "transit": (
        "METHODS", "RRTSettings", "TRANSIT_CLEAR_M", "TRANSIT_LIFT_M", "TransitResult",
        "faster_transit", "plan_transit", "rrt_connect", "time_bound", "via_paths"
    ),
    "certificates": ("certify_run", "graspability_certificate"),
})
