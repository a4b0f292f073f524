"""Tests of tools/physics_splice.py: a carry re-timed along its TCP path keeps its joints."""

import importlib.util
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from regrasp_exec.timing.phases import fk_tcp

TOOL = Path(__file__).resolve().parents[2] / "tools" / "physics_splice.py"


def _tool():
    spec = importlib.util.spec_from_file_location("physics_splice", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(q_before, q_carry, q_after):
    """A fake run: a transit, one carry, a retreat (phases 0, 1, 2), 1 kHz."""
    q = np.concatenate([q_before, q_carry, q_after])
    phase = np.repeat([0, 1, 2], [len(q_before), len(q_carry), len(q_after)])
    T = len(q)
    traj = {"t": np.arange(T) * 0.001, "q": q, "phase": phase,
            "gripper": np.where(phase == 1, 0.03, 0.08),
            "object_pose": np.tile(np.eye(4), (T, 1, 1))}
    report = {"motion": {"phases": [{"name": "transit"}, {"name": "carry"}, {"name": "retreat"}]}}
    return SimpleNamespace(report=report, trajectory=traj)


def test_splice_keeps_the_joint_run_and_takes_the_other_timing(panda):
    tool = _tool()
    qa = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    qb = qa + np.array([0.4, 0.2, -0.3, 0.3, 0.2, -0.2, 0.5])
    line = lambda s: qa + np.asarray(s)[:, None] * (qb - qa)  # noqa: E731
    # the same joint line, sampled uniformly (100 samples) and slow-fast (s = u^2, 170)
    u = np.linspace(0.0, 1.0, 170)
    joints = _run(np.tile(qa, (5, 1)), line(np.linspace(0, 1, 100)), np.tile(qb, (7, 1)))
    timing = _run(np.tile(qa, (9, 1)), line(u**2), np.tile(qb, (3, 1)))
    out = tool.splice(panda, joints, timing, 0)
    ph = out["phase"]
    assert len(out["q"]) == 5 + 170 + 7 and np.array_equal(np.bincount(ph), [5, 170, 7])
    # before and after the carry: the joint run's own samples
    np.testing.assert_array_equal(out["q"][:5], joints.trajectory["q"][:5])
    np.testing.assert_array_equal(out["q"][-7:], joints.trajectory["q"][-7:])
    # in the carry: the joint run's path at the timing run's points along it
    q_c = out["q"][ph == 1]
    np.testing.assert_allclose(q_c, line(u**2), atol=1e-4)
    # and the TCP goes where the timing run's TCP goes, at the same samples
    d = np.linalg.norm(fk_tcp(panda, q_c)[:, :3, 3] - fk_tcp(panda, line(u**2))[:, :3, 3], axis=1)
    assert d.max() < 1e-4
    assert np.all(out["gripper"][ph == 1] == 0.03)
    np.testing.assert_allclose(np.diff(out["t"]), 0.001)


def test_arc_fraction_counts_rotation(panda):
    tool = _tool()
    M = np.tile(np.eye(4), (3, 1, 1))
    M[1, :3, 3] = [0.01, 0.0, 0.0]  # 1 cm, then a 0.1 rad turn in place (= 1 cm of arc)
    c, s = np.cos(0.1), np.sin(0.1)
    M[2, :3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    M[2, :3, 3] = M[1, :3, 3]
    np.testing.assert_allclose(tool.arc_fraction(M), [0.0, 0.5, 1.0], atol=1e-9)
