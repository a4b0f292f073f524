"""The suite stage: many runs at once.

Takes: plan files and initial poses, or a seed. Gives: random task suites written as plans
(``tasks``), sweeps over poses or tasks with resumable ``trials.jsonl`` (``sweep``) and their
summary tables (``sweep_summary``).
"""

from .._lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(__name__, {
    "tasks": (
        "SKELETONS", "Task", "make_tasks", "random_tasks", "rejection", "save_tasks",
        "write_tasks"
    ),
    "sweep_summary": (
        "SUMMARY_COLUMNS", "failure_lines", "median_robot_time", "summarize", "summary_tables"
    ),
    "sweep": (
        "SweepOptions", "SweepSummary", "Trial", "describe_object", "make_task_trials",
        "make_trials", "run_sweep", "run_trial"
    ),
})
