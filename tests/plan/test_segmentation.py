"""Screw segmentation of demonstrations (regrasp_exec.plan.segmentation) and `regrasp segment`."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from regrasp_exec.exceptions import DemoError
from regrasp_exec.plan.segmentation import (
    load_demo,
    quat_distance,
    segment_demo_to_plan,
    segment_poses,
)

from ..conftest import REPO

DEMO = REPO / "plans" / "demos" / "pringles_pour_demo.csv"
TRUTH = REPO / "plans" / "demos" / "pringles_pour_demo.truth.yaml"
OBJECT = REPO / "plans" / "demos" / "pringles.yaml"


def test_known_segments_come_back():
    demo = load_demo(DEMO)
    seg = segment_poses(demo.poses, demo.quats, pos_tol=0.015, rot_tol=0.15)
    truth = yaml.safe_load(TRUTH.read_text())["segments"]
    assert seg.segments == len(truth) == 3
    for b, t in zip(seg.breaks[1:], truth):
        end = np.array(t["end"])
        assert np.linalg.norm(demo.poses[b][:3, 3] - end[:3, 3]) <= 0.015
        R = demo.poses[b][:3, :3].T @ end[:3, :3]
        angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
        assert angle <= 0.15
    assert max(seg.max_pos_dev) <= 0.015 and max(seg.max_rot_dev) <= 0.15


def test_tighter_tolerance_gives_more_segments():
    demo = load_demo(DEMO)
    loose = segment_poses(demo.poses, demo.quats, 0.015, 0.15)
    tight = segment_poses(demo.poses, demo.quats, 0.0005, 0.002)
    assert tight.segments > loose.segments


def test_quat_distance_double_cover():
    """Zero between q and -q (the same rotation); between different rotations the smaller of
    |a - b| and |a + b|, whichever sign either is given with."""
    q = np.array([0.5, 0.5, 0.5, 0.5])
    assert quat_distance(q, -q)[0] == pytest.approx(0.0)
    assert quat_distance(q, q)[0] == pytest.approx(0.0)
    a = np.array([1.0, 0.0, 0.0, 0.0])
    b = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])  # 90 deg about x
    expected = np.sqrt(2.0 - np.sqrt(2.0))  # |a - b| = 2 sin(pi / 8), |a + b| = 2 cos(pi / 8)
    for sa in (1.0, -1.0):
        for sb in (1.0, -1.0):
            assert quat_distance(sa * a, sb * b)[0] == pytest.approx(expected, abs=1e-12)
    # batched, row by row
    np.testing.assert_allclose(quat_distance(np.array([a, a, q]), np.array([b, -a, -q])),
                               [expected, 0.0, 0.0], atol=1e-12)


def test_segment_writes_a_valid_plan(tmp_path):
    out = tmp_path / "pour.yaml"
    seg = segment_demo_to_plan(DEMO, OBJECT, out)
    plan = yaml.safe_load(out.read_text())
    assert len(plan["motions"]) == seg.segments == 3
    assert all(set(m) == {"pose"} for m in plan["motions"])
    assert plan["object"]["pose"]["xyz"] == pytest.approx([0.5, -0.1, 0.125], abs=0.003)


def test_cli_segment(tmp_path):
    from regrasp_exec.cli import main

    out = tmp_path / "p.yaml"
    assert main(["segment", str(DEMO), "--object", str(OBJECT), "-o", str(out)]) == 0
    assert main(["check", str(out)]) == 0


HEADER = "t,x,y,z,qw,qx,qy,qz\n"
ROW = "{t},0.5,0,0.1,1,0,0,0\n"


@pytest.mark.parametrize(
    "text, where",
    [
        ("t,x,y,z,qw,qx,qy\n0,0.5,0,0.1,1,0,0\n1,0.5,0,0.1,1,0,0\n", "header"),
        (HEADER + ROW.format(t=0) + "1,0.5,nan,0.1,1,0,0,0\n", "line 3, column y"),
        (HEADER + ROW.format(t=0) + "1,0.5,0,0.1,0.9,0,0,0\n", "line 3, columns qw..qz"),
        (HEADER + ROW.format(t=1) + ROW.format(t=0.5), "line 3, column t"),
        (HEADER + ROW.format(t=0) + "1,0.5,zero,0.1,1,0,0,0\n", "line 3, column y"),
        (HEADER + ROW.format(t=0), "at least 2 rows"),
        ("", "header"),
    ],
)
def test_bad_csv(tmp_path, text, where):
    p = tmp_path / "demo.csv"
    p.write_text(text)
    with pytest.raises(DemoError) as e:
        load_demo(p)
    assert where in str(e.value) and str(p) in str(e.value)


def test_bad_csv_cli_exit_2(tmp_path, capsys):
    from regrasp_exec.cli import main

    p = tmp_path / "demo.csv"
    p.write_text(HEADER + ROW.format(t=0) + "1,0.5,0,0.1,2,0,0,0\n")
    assert main(["segment", str(p), "--object", str(OBJECT), "-o", str(tmp_path / "x.yaml")]) == 2
    err = capsys.readouterr().err
    assert "columns qw..qz" in err and "Traceback" not in err
