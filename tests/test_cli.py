"""The command line: exit codes, one-line errors, the summary, the outputs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from regrasp_exec.cli import main

from .conftest import REPO
from .plan.test_plan import BAD_PLANS

GEOMETRY_BAD = [
    # object wider than the gripper on every face pair
    ("too_wide", "object: {shape: box, size: [0.2, 0.1, 0.15], mass: 0.4, pose: {xyz: [0.5, 0, 0.075]}}\n"
     "motions:\n  - pickup: {height: 0.1}\n", "object"),
    # a motion into the table
    ("into_table", "object: {shape: box, size: [0.16, 0.06, 0.21], mass: 0.4, pose: {xyz: [0.5, 0, 0.105]}}\n"
     "motions:\n  - translate: {direction: [0, 0, -1], distance: 0.05}\n", "motions[0]"),
    # an obstacle where the object stands, or in the robot's base
    ("obstacle_in_the_object", "object: {shape: box, size: [0.16, 0.06, 0.21], mass: 0.4, pose: {xyz: [0.5, 0, 0.105]}}\n"
     "environment: {obstacles: [{box: {size: [0.1, 0.1, 0.1], pose: {xyz: [0.55, 0, 0.05]}}}]}\n"
     "motions:\n  - pickup: {height: 0.1}\n", "environment.obstacles[0].box"),
    ("obstacle_in_the_base", "object: {shape: box, size: [0.16, 0.06, 0.21], mass: 0.4, pose: {xyz: [0.5, 0, 0.105]}}\n"
     "environment: {obstacles: [{cylinder: {radius: 0.05, height: 0.1, pose: {xyz: [0, 0, 0.05]}}}]}\n"
     "motions:\n  - pickup: {height: 0.1}\n", "environment.obstacles[0].cylinder"),
]


@pytest.mark.parametrize("name, text, key_path", BAD_PLANS + GEOMETRY_BAD,
                         ids=[b[0] for b in BAD_PLANS + GEOMETRY_BAD])
def test_bad_plan_exit_2_names_key_path(tmp_path, capsys, name, text, key_path):
    p = tmp_path / f"{name}.yaml"
    p.write_text(text)
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert key_path in err and str(p) in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_bad_plan_subprocess_no_traceback(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("object: {shape: sphere, size: [0.1], mass: 1}\nmotions:\n  - pickup: {height: 0.1}\n")
    r = subprocess.run([sys.executable, "-m", "regrasp_exec.cli", "run", str(p), "--no-motion",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 2
    assert "object.shape" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "o" / "report.json").exists()


def test_missing_file_exit_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.yaml"), "--no-motion"]) == 2
    assert "nope.yaml" in capsys.readouterr().err


def test_bad_flag_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["run", "x.yaml", "--metric-solver", "gurobi"])
    assert e.value.code == 2


def test_check_shipped_plans(capsys):
    plans = sorted((REPO / "plans").glob("*.yaml"))
    assert len(plans) >= 9
    assert main(["check", *map(str, plans)]) == 0


def test_run_no_motion_report(tmp_path, capsys):
    out = tmp_path / "o"
    code = main(["run", str(REPO / "plans" / "cheezit_pivot3.yaml"), "--no-motion", "--out", str(out),
                 "--dump-metric", str(tmp_path / "m.npz")])
    assert code == 0
    text = capsys.readouterr().out
    assert "alpha = 2" in text and "timings:" in text
    rep = json.loads((out / "report.json").read_text())
    for key in ("plan", "alpha", "regrasps", "table_height", "partition", "gamma", "segments",
                "grasps", "motion", "timings_s"):
        assert key in rep
    assert rep["motion"] is None
    assert rep["alpha"] == len(rep["partition"]) == len(rep["gamma"]) == len(rep["grasps"])
    assert sorted(i for g in rep["partition"] for i in g) == list(range(len(rep["segments"])))
    assert rep["timings_s"]["metric"] > 0 and rep["timings_s"]["total"] >= rep["timings_s"]["metric"]
    for s in rep["segments"]:
        assert set(s["screw"]) == {"axis", "point", "pitch", "angle", "distance"}
        assert s["candidates"] > 0 and 0 < s["region_size"] <= s["candidates"]
    import numpy as np

    m = np.load(tmp_path / "m.npz")
    assert m["contacts_0"].shape[1:] == (2, 3) and m["eta_0"].shape == (m["contacts_0"].shape[0],)
    for k in ("mass", "mu", "e_r", "sigma", "f_max", "mu_env", "screw_0", "translation_0",
              "env_points_0", "env_sliding_0", "com_0", "normals_0"):
        assert k in m


def test_run_no_report_writes_json_only(tmp_path, capsys):
    """--no-report: report.json (the same keys) and no human report, no plot; the human
    report of an earlier run in the folder is removed (it would describe another run)."""
    out = tmp_path / "o"
    plan = str(REPO / "plans" / "cheezit_pivot3.yaml")
    assert main(["run", plan, "--no-motion", "--out", str(out)]) == 0
    assert (out / "report.md").is_file() and list(out.glob("metric_seg*.png"))
    full = json.loads((out / "report.json").read_text())
    capsys.readouterr()
    assert main(["run", plan, "--no-motion", "--no-report", "--out", str(out)]) == 0
    assert "report: " in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["report.json"]
    rep = json.loads((out / "report.json").read_text())
    assert set(rep) == set(full) and rep["partition"] == full["partition"]
