"""Every error regrasp-exec raises derives from :class:`RegraspError`.

Errors carry their evidence as attributes (file, key path, phase, segment,
joint, ...) so that the CLI and the report can say exactly what went wrong.
"""

from __future__ import annotations

from pathlib import Path


class RegraspError(Exception):
    """Base class of every error raised by regrasp-exec."""


class InputError(RegraspError):
    """Bad user input (plan, robot file, cloud, demonstration): exit code 2.

    Attributes:
        file: The offending file.
        key_path: Where in the file, e.g. ``motions[2].pivot.edge`` ("" for the whole file).
        expected: What was expected there, naming the valid alternatives.
        got: What was found (optional).
    """

    def __init__(self, file: str | Path, key_path: str, expected: str, got: object = None):
        self.file = str(file)
        self.key_path = key_path
        self.expected = expected
        self.got = got
        where = f"{self.file}: {key_path}" if key_path else self.file
        msg = f"{where}: {expected}"
        if got is not None:
            text = repr(got)
            if len(text) > 80:
                text = text[:77] + "..."
            msg += f" (got {text})"
        super().__init__(msg)


class PlanError(InputError):
    """A plan skeleton YAML file is invalid."""


class RobotFileError(InputError):
    """A robot description file (``robots/*.yaml``) is invalid."""


class CloudError(InputError):
    """A point cloud cannot be loaded or is unusable (empty, NaN, too wide)."""


class DemoError(InputError):
    """A demonstration CSV is invalid."""


class MetricError(RegraspError):
    """The grasp metric could not be evaluated (solver failure)."""


class MotionFailure(RegraspError):
    """A robot motion phase failed.

    Attributes:
        phase: Phase name (``transit``, ``approach``, ``carry``, ``retreat``, ...).
        cause: One of ``joint_limit``, ``singularity``, ``unreachable``, ``collision``,
            ``tracking``, ``no_grasp``, ``planner`` (a sampling motion planner found no
            path within its budget: not a proof that none exists).
        segments: Segment indices involved (0-based).
        joint: Name of the joint at its limit, if any.
        detail: Free text evidence (distances, pair names, ...).
        same_on: Which other tries of the same grasp fail the same way, as far as this
            failure shows: ``"ways out"`` (every other way out of the grasp: the failure
            lies before the retreat, in the carry's layers that every way out shares) or
            ``"every way"`` (every other way in and out: it lies at a pose they all
            share); None when it says nothing about them (``executive/ways.py`` tries
            those).
    """

    CAUSES = ("joint_limit", "singularity", "unreachable", "collision", "tracking", "no_grasp",
              "planner")

    def __init__(
        self,
        phase: str,
        cause: str,
        segments: tuple[int, ...] = (),
        joint: str | None = None,
        detail: str = "",
        same_on: str | None = None,
    ):
        if cause not in self.CAUSES:
            raise ValueError(f'cause "{cause}" not in {list(self.CAUSES)}')
        self.phase = phase
        self.cause = cause
        self.segments = tuple(segments)
        self.joint = joint
        self.detail = detail
        if same_on not in (None, "ways out", "every way"):
            raise ValueError(f'same_on "{same_on}" not in [None, "ways out", "every way"]')
        self.same_on = same_on
        parts = [f"{phase}: {cause}"]
        if self.segments:
            parts.append(f"segments {list(self.segments)}")
        if joint:
            parts.append(f"joint {joint}")
        if detail:
            parts.append(detail)
        super().__init__(", ".join(parts))

    def __reduce__(self):  # pickles with its fields (a try computed in a forked child)
        return (type(self), (self.phase, self.cause, self.segments, self.joint, self.detail,
                             self.same_on))


class ViewerError(RegraspError):
    """The 3D viewer (meshcat server) could not be started or reached."""
