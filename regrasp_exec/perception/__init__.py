"""The object stage: the object's points and its frame.

Takes: the plan's ``ObjectSpec`` (a primitive, a cloud file or a depth image, a camera pose).
Gives: ``ObjectModel`` (points at g1 after outlier removal, the minimum-area ``BoundingBox``,
the table height, the segmentation record of a raw scene). Modules: ``bounding_box``,
``camera`` (depth images, camera frames), ``primitives`` (synthetic scans), ``scene`` (table
plane and clusters of a raw scene), ``point_cloud`` (``build_object``), ``obstacles`` (the
plan's obstacles and the camera's other clusters as coal shapes: ``Obstacle``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "bounding_box": (
        "BOTTOM_QUANTILE", "TABLE_MARGIN", "BoundingBox", "convex_hull_2d", "fit_bounding_box",
        "min_area_rectangle", "transform_points"
    ),
    "camera": (
        "FOV_DEG", "Intrinsics", "backproject", "camera_rays", "depth_image_points", "look_at",
        "ray_depth", "raycast", "read_png", "render_depth", "write_depth_png"
    ),
    "primitives": (
        "PRIMITIVE", "lattice_surface", "primitive_extents", "primitive_mesh", "synthesize_scan"
    ),
    "scene": (
        "TablePlane", "SceneCut", "VOXEL_DEFAULT", "VOXEL_AUTO_POINTS", "cluster_labels",
        "crop_mask", "cut_scene", "check_fits_gripper", "drop_non_finite", "find_table",
        "is_raw_scene", "voxel_downsample"
    ),
    "obstacles": (
        "OBSTACLE_KINDS", "Obstacle", "cluster_obstacles", "obstacle_entry", "plan_obstacles",
        "read_mesh"
    ),
    "point_cloud": (
        "ObjectModel", "CLOUD_SUFFIXES", "MIN_POINTS", "read_cloud", "load_cloud",
        "remove_outliers", "outlier_index", "build_object"
    ),
})
