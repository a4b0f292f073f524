"""report.PlotPool: plots drawn in worker processes are the plots drawn in-process."""

from __future__ import annotations

import pytest

from regrasp_exec.executive import RunOptions, run_plan, write_outputs
from regrasp_exec.report.write import PlotPool

from ..conftest import REPO


@pytest.fixture(scope="module")
def run():
    return run_plan(REPO / "plans" / "spam_pour.yaml", RunOptions(motion=False))


def test_pool_writes_the_same_files(tmp_path, run):
    plain = write_outputs(run, tmp_path / "plain")
    with PlotPool(2) as pool:
        early = run_plan(REPO / "plans" / "spam_pour.yaml", RunOptions(motion=False), pool=pool)
        pooled = write_outputs(early, tmp_path / "pool", pool=pool)
    pngs = [k for k in plain if plain[k].suffix == ".png"]
    assert len(pngs) == len(run.report["segments"]) + len(run.report["partition"])
    for k in pngs:
        assert pooled[k].read_bytes() == plain[k].read_bytes(), k


def test_pool_reports_a_failing_plot(run):
    with PlotPool(2) as pool:
        with pytest.raises(RuntimeError, match="a plot worker failed"):
            pool.render(run.artifacts, [("plot_segment_metric", (99, None))])
        # the pool still works after a failure
        (png,) = pool.render(run.artifacts, [("plot_segment_metric", (0, None))])
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
