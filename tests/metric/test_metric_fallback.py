"""The fast metric's failures: a candidate the batched interior point loses is solved again
by IPOPT (random task 65 of seed 31 lost one of 365 and the run ended in a MetricError)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from .test_grasp_metric import PARAMS, _rel_err, _small_setup


def test_a_candidate_the_fast_solver_loses_is_solved_by_ipopt(monkeypatch):
    pytest.importorskip("regrasp_exec.metric.metric_fast")
    from regrasp_exec.metric import grasp_metric, metric_fast
    from regrasp_exec.metric.conic_ipm import FAILED

    obj, segs, cands = _small_setup()
    real = metric_fast.solve_batches
    lost = {1: [0, 3]}  # segment -> positions (among the supported candidates) made to fail

    def losing(problems):
        out = real(problems)
        for s, pos in lost.items():
            status = out[s].status.copy()
            status[pos] = FAILED
            out[s] = dataclasses.replace(out[s], eta=np.where(status == FAILED, np.nan,
                                                              out[s].eta), status=status)
        return out

    monkeypatch.setattr(metric_fast, "solve_batches", losing)
    fast = grasp_metric.evaluate_segments(cands, obj, segs, PARAMS, solver="fast")
    ipopt = grasp_metric.evaluate_segments(cands, obj, segs, PARAMS, solver="ipopt")
    m = cands.supported
    assert np.isfinite(fast.eta[:, m]).sum() == np.isfinite(ipopt.eta[:, m]).sum()
    assert _rel_err(fast.eta[:, m].ravel(), ipopt.eta[:, m].ravel()).max() <= 1e-3
