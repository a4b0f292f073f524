"""A call computed in a forked child process, its result sent back pickled.

The group loop (:meth:`tries._Tries._compare_grasps`) tries a group's grasps one after
the other; each try is independent of the others, so with ``RunOptions.workers`` > 1 the
next try runs in a child forked from the planner while the planner computes the current
one. A fork copies the planner as it is (robot, collision scene, screen hints), so the
child computes exactly what the planner would have computed; nothing is sent to it.

Only POSIX ``os.fork`` is used (no multiprocessing pool: a pool's workers would hold a
stale copy of the planner). A child that fails in any way (an exception, a result that
cannot be pickled, a crash) returns nothing, and the caller computes the call itself, so
its exception, if any, is raised where a user sees it.
"""

from __future__ import annotations

import os
import pickle
import signal
from collections.abc import Callable
from typing import Any

__all__ = ["Forked", "OnIdle", "can_fork", "cancel_jobs"]


def can_fork() -> bool:
    """Whether this platform forks (Linux, macOS; not Windows)."""
    return hasattr(os, "fork")


def cancel_jobs(ahead: dict) -> None:
    """Stop the forked tries of ``ahead`` (try index -> ``(Forked, seed)`` or None, of
    :meth:`tries._Tries._speculate`) whose results are not needed."""
    for job in ahead.values():
        if job is not None:
            job[0].cancel()


class Forked:
    """``fn()`` running in a forked child; :meth:`result` waits for it.

    Args:
        fn: A call without arguments whose result pickles.
    """

    def __init__(self, fn: Callable[[], Any]):
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: compute, send, leave without the parent's exit handlers
            os.close(r)
            try:
                data = pickle.dumps((True, fn()), protocol=pickle.HIGHEST_PROTOCOL)
            except BaseException:  # noqa: BLE001 - the parent recomputes and raises
                data = pickle.dumps((False, None))
            try:
                with os.fdopen(w, "wb") as f:
                    f.write(data)
            finally:
                os._exit(0)  # no exit handlers, no flush of the parent's buffered output
        os.close(w)
        self._pid, self._fd = pid, r
        self._done = False

    def result(self) -> tuple[bool, Any]:
        """``(True, fn())`` from the child, or ``(False, None)`` when it gave nothing."""
        if self._done:
            raise RuntimeError("the result of a forked call is taken once")
        self._done = True
        try:
            with os.fdopen(self._fd, "rb") as f:
                data = f.read()
        finally:
            os.waitpid(self._pid, 0)
        try:
            return pickle.loads(data)
        except Exception:  # noqa: BLE001 - a truncated pipe: the child died
            return False, None

    def cancel(self) -> None:
        """Stop the child (its result is not needed)."""
        if self._done:
            return
        self._done = True
        try:
            os.kill(self._pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.close(self._fd)
        os.waitpid(self._pid, 0)


class OnIdle:
    """A call to make in a forked child once a core is idle: :meth:`start` forks it (the
    first call only), :meth:`result` takes its result later, ``(False, None)`` when it was
    never started or gave nothing.

    Args:
        fn: A call without arguments whose result pickles.
    """

    def __init__(self, fn: Callable[[], Any]):
        self._fn = fn
        self._job: Forked | None = None

    @property
    def started(self) -> bool:
        return self._job is not None

    def start(self) -> None:
        if self._job is None and can_fork():
            self._job = Forked(self._fn)

    def result(self) -> tuple[bool, Any]:
        return (False, None) if self._job is None else self._job.result()
