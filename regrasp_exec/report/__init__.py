"""The report stage: ``report.json``, ``report.md``, ``report.html`` and their plots.

Takes: a run's result (plan, object, metric, partition, phases, trajectory). Gives: the report's
data (``data``), its plots (``plots``, drawn on ``raster``'s canvas), the Markdown/HTML text
(``render``) and the files written (``write``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "data": (
        "RunArtifacts", "build_artifacts", "build_report", "grasp_choice", "json_safe",
        "segment_entry"
    ),
    "plots": (
        "AXES", "GROUP_COLORS", "REGION_COLOR", "metric_colors", "plot_group", "plot_joints",
        "plot_segment_metric", "plot_segmentation"
    ),
    "raster": ("Axes", "Canvas", "legend", "nice_ticks"),
    "render": ("render_html", "render_md", "report_blocks"),
    "write": ("add_section", "add_simulation_section", "write_reports"),
})
