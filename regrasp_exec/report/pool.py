"""Worker processes that draw the report's plots while the plan runs.

A plot call is ``(plot function name, arguments)``, the function one of
:mod:`regrasp_exec.report.plots`; :func:`draw_call` draws one in-process,
:class:`PlotPool` draws batches of them in forked processes (the same files).
"""

from __future__ import annotations

from pathlib import Path

from .data import RunArtifacts
from .plots import plot_group, plot_joints, plot_segment_metric, plot_segmentation

__all__ = ["PLOT_NICE", "PlotPool", "draw_call"]

#: Niceness added to the plot processes (:func:`_plot_worker`, its helpers inherit it).
PLOT_NICE = 10

_PLOTS = {"plot_group": plot_group, "plot_segment_metric": plot_segment_metric,
          "plot_joints": plot_joints, "plot_segmentation": plot_segmentation}


def draw_call(art: RunArtifacts, call: tuple[str, tuple]) -> Path | bytes:
    """Draw one plot call in this process (its path, or the PNG's bytes for a call without one)."""
    name, args = call
    return _PLOTS[name](art, *args)


def _draw(art: RunArtifacts, calls: list) -> tuple:
    try:
        return ("ok", [draw_call(art, c) for c in calls])
    except Exception as e:  # sent back and re-raised in the parent, with the worker's trace
        import traceback

        return ("error", (e, traceback.format_exc()))


def _plot_helper(conn) -> None:
    """A second drawing process, forked by :func:`_plot_worker` once matplotlib is imported."""
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg is None:
            return
        conn.send(_draw(*msg))


def _plot_worker(conn, helpers: int) -> None:
    """Body of a :class:`PlotPool` process.

    Imports matplotlib (the slow part, done while the plan runs), then forks
    ``helpers`` more drawing processes that inherit the imported modules, so that
    only one import competes with the planner for the CPU. Each batch of calls is
    split over itself and its helpers.
    """
    import multiprocessing as mp
    import os

    # Below the planner in the scheduler's order: the plots drawn while the plan is
    # computed take the cores the planner leaves idle, not its share (its speculative
    # tries need the second core); at the end nothing else runs.
    try:
        os.nice(PLOT_NICE)
    except (AttributeError, OSError):  # no nice on this platform
        pass
    try:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
    except Exception:  # the draw call will raise the real error
        pass
    ctx = mp.get_context("fork")
    subs = []
    for _ in range(helpers):
        a, b = ctx.Pipe()
        proc = ctx.Process(target=_plot_helper, args=(b,), daemon=True)
        proc.start()
        b.close()
        subs.append((proc, a))
    try:
        while True:
            try:
                msg = conn.recv()
            except EOFError:  # the parent is gone
                return
            if msg is None:
                return
            art, calls = msg
            n = len(subs) + 1
            for k, (_, sub) in enumerate(subs, start=1):
                if calls[k::n]:
                    sub.send((art, calls[k::n]))
            status, mine = _draw(art, calls[0::n])
            results = [None] * len(calls)
            if status == "ok":
                results[0::n] = mine
            for k, (_, sub) in enumerate(subs, start=1):
                if calls[k::n]:
                    st, value = sub.recv()
                    if st == "error" and status == "ok":
                        status, mine = st, value
                    elif st == "ok":
                        results[k::n] = value
            conn.send((status, mine) if status == "error" else ("ok", results))
    finally:
        for proc, sub in subs:
            try:
                sub.send(None)
            except OSError:
                pass
            proc.join(timeout=5)


class PlotPool:
    """Processes that import matplotlib ahead of time and draw the report's plots in parallel.

    Importing matplotlib and drawing the figures costs more than planning a plan;
    started before the pipeline runs, the pool imports it on the other core while
    the plan is computed, then draws the figures on ``workers`` processes. The
    files are the same as drawn in-process. Use as a context manager, or call
    :meth:`close`.
    """

    def __init__(self, workers: int = 2):
        import multiprocessing as mp
        import queue
        import threading

        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        # not a daemon: it forks its helpers once matplotlib is imported
        self._proc = ctx.Process(target=_plot_worker, args=(child, max(0, workers - 1)))
        self._proc.start()
        child.close()
        self._tickets = 0
        # The batches go out on a thread of this process: the worker reads them only once
        # matplotlib is imported, and a batch (the run's arrays, about 2 MB) is larger than
        # the pipe's buffer, so a send from the caller would wait for that import.
        self._outbox: queue.Queue = queue.Queue()
        self._sent: list[BaseException] = []
        self._sender = threading.Thread(target=self._send_all, daemon=True)
        self._sender.start()

    def _send_all(self) -> None:
        while True:
            msg = self._outbox.get()
            if msg is None:
                return
            try:
                self._conn.send(msg)
            except BaseException as e:  # raised in the caller by collect
                self._sent.append(e)
                return

    def submit(self, art: RunArtifacts, calls: list[tuple[str, tuple]]) -> int:
        """Start drawing ``calls`` (plot function name, arguments); returns a ticket.

        Returns at once: the batch is sent and drawn while the caller goes on;
        :meth:`collect` waits for the results. Tickets must be collected in the order
        they were submitted.
        """
        self._outbox.put((art, list(calls)))
        self._tickets += 1
        return self._tickets

    def collect(self, ticket: int) -> list:
        """The results of a :meth:`submit` (paths, or PNG bytes for calls without a path), in order."""
        while not self._conn.poll(0.05):
            if self._sent:
                raise RuntimeError("the plots could not be sent to the plot worker") \
                    from self._sent[0]
            if not self._proc.is_alive():
                raise RuntimeError("the plot worker ended before it drew the plots")
        status, value = self._conn.recv()
        if status == "error":
            err, trace = value
            raise RuntimeError(f"a plot worker failed:\n{trace}") from err
        return value

    def render(self, art: RunArtifacts, calls: list[tuple[str, tuple]]) -> list:
        """Draw ``calls`` and wait for them."""
        return self.collect(self.submit(art, calls))

    def close(self) -> None:
        self._outbox.put(None)
        self._sender.join(timeout=10)
        try:
            self._conn.send(None)
            self._conn.close()
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.kill()

    def __enter__(self) -> PlotPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
