"""The README's examples run (DESIGN.md section 8: examples run as tests)."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys

import pytest

from .conftest import REPO

README = (REPO / "README.md").read_text()


def _commands(section: str) -> list[str]:
    body = README.split(section, 1)[1]
    block = re.search(r"```bash\n(.*?)```", body, re.S).group(1)
    return [line.split("#", 1)[0].strip() for line in block.splitlines() if line.strip()]


def test_first_lines_are_the_two_make_commands():
    first = _commands("# regrasp-exec")
    assert [c.split()[:2] for c in first] == [["make", "run"], ["make", "test"]]
    assert "make test" in (REPO / ".ci" / "run").read_text()


@pytest.mark.parametrize("command", [c for c in _commands("## Using it") if "--view" not in c])
def test_usage_example_runs(command, tmp_path):
    argv = shlex.split(command)
    assert argv[0] == ".venv/bin/regrasp"
    args = []
    for a in argv[1:]:
        if a.startswith("out/"):
            args.append(str(tmp_path / a[len("out/"):]))
        elif "*" in a:  # the shell's glob
            args.extend(sorted(str(p.relative_to(REPO)) for p in REPO.glob(a)))
        else:
            args.append(a)
    argv = [sys.executable, "-m", "regrasp_exec.cli", *args]
    r = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr


def test_physics_and_export_examples_run_in_order(tmp_path):
    """The physics-check block: a run with --simulate, then simulate and export on its folder.
    Slippery fingers (--sim-friction 0.01) make the physics fail: exit 1, as documented."""
    codes = []
    for command in _commands("### Physics check and export"):
        argv = shlex.split(command)
        assert argv[0] == ".venv/bin/regrasp"
        args = [str(tmp_path / a[len("out/"):]) if a.startswith("out/") else a for a in argv[1:]]
        r = subprocess.run([sys.executable, "-m", "regrasp_exec.cli", *args], cwd=REPO,
                           capture_output=True, text=True, timeout=600)
        assert "Traceback" not in r.stderr, r.stderr
        codes.append(r.returncode)
    assert codes == [0, 1, 0, 0], codes
    assert (tmp_path / "cz" / "trajectory_ros2.yaml").exists()
    assert (tmp_path / "cz" / "trajectory.csv").exists()


def test_make_run_prints_alpha_and_groups():
    """What `make run` runs (the Makefile's run target), without the set-up."""
    make = (REPO / "Makefile").read_text()
    assert "$(BIN)/regrasp run $(PLAN)\n" in make and "plans/cheezit_pivot3.yaml" in make
    r = subprocess.run([sys.executable, "-m", "regrasp_exec.cli", "run", "plans/cheezit_pivot3.yaml",
                        "--out", "out/test-make-run"], cwd=REPO, capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "alpha = 2" in r.stdout and "grasp 1: segments" in r.stdout and "grasp 2: segments" in r.stdout
    assert "motion: feasible" in r.stdout
