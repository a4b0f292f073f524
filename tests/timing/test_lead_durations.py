"""A retreat's robot time without its phases: :meth:`Lead.alone_durations` is the same float
as the durations of the phases :meth:`Lead.alone` builds (recheck off), which the grasp
comparison (executive/tries.py) used to build only to read their durations."""

from __future__ import annotations

import numpy as np
import pytest

from regrasp_exec.timing.transit_timing import Lead


def _retreat(panda, n: int = 12) -> tuple[np.ndarray, np.ndarray]:
    q0 = np.array([0.1, -0.4, 0.05, -2.2, 0.02, 1.9, 0.8])
    q1 = q0 + np.array([0.05, -0.12, 0.02, 0.15, 0.0, -0.05, 0.03])
    q = np.linspace(q0, q1, n)
    return q, np.array([panda.tcp_pose(x) for x in q])


@pytest.mark.parametrize("width, opening", [(0.05, 0.07), (0.031, 0.08), (0.06, 0.06)])
def test_alone_durations_are_the_phases_durations(panda, width, opening):
    q, ref = _retreat(panda)
    lead = Lead(q, ref, None, opening, np.eye(4), 0, (0,), None, width)
    phases = lead.alone(panda, recheck=False)
    got = lead.alone_durations(panda)
    assert [p.name for p in phases] == ["open", "retreat"]
    assert got == tuple(p.duration for p in phases)  # bit for bit
    assert got[1] > 0.0
    assert got[0] == pytest.approx(panda.spec.gripper.move_time(width, opening), abs=1e-3)
