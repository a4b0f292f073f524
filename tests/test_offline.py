"""No network at run time, and deterministic outputs.

``regrasp run`` runs once normally and once inside a network namespace with
no interfaces (``unshare -n`` from util-linux; needs root or user namespaces).
Both runs, and a second normal run, must give the same ``report.json`` (up to
wall-time keys) and bitwise equal ``trajectory.npz`` arrays.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
PLAN = "plans/pringles_pour.yaml"  # grasp stages and a full motion (pickup + pour), ~8 s
WALL_TIME_KEYS = ("timings_s", "time_s", "elapsed_s", "per_segment_time_s", "wall_time_s")
PROBE = (
    "import socket, sys\n"
    "s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)\n"
    "try:\n"
    "    s.connect(('192.0.2.1', 9))\n"  # TEST-NET-1: never routed, nothing is sent
    "except OSError as e:\n"
    "    print('unreachable', e.errno)\n"
    "    sys.exit(0)\n"
    "print('route exists')\n"
    "sys.exit(1)\n"
)


def _cmd() -> list[str]:
    script = Path(sys.executable).with_name("regrasp")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-c", "import sys; from regrasp_exec.cli import main; sys.exit(main())"]


def _run(out: Path, prefix: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    proc = subprocess.run([*prefix, *_cmd(), "run", PLAN, "--out", str(out)], cwd=REPO,
                          capture_output=True, text=True, timeout=400)
    assert proc.returncode in (0, 1), f"exit {proc.returncode}:\n{proc.stderr[-3000:]}"
    return proc


def _strip(x, out_dir: str):
    """The report without wall-time keys, with the output folder replaced by a placeholder."""
    if isinstance(x, dict):
        return {k: _strip(v, out_dir) for k, v in x.items()
                if k not in WALL_TIME_KEYS and not k.endswith("_time_s")}
    if isinstance(x, list):
        return [_strip(v, out_dir) for v in x]
    if isinstance(x, str):
        return x.replace(out_dir, "<out>")
    return x


def _outputs(out: Path) -> tuple[dict, dict[str, np.ndarray] | None]:
    report = _strip(json.loads((out / "report.json").read_text()), str(out))
    npz = out / "trajectory.npz"
    if not npz.exists():
        return report, None
    with np.load(npz) as z:
        return report, {k: np.array(z[k]) for k in z.files}


def _assert_same(a: Path, b: Path) -> None:
    ra, ta = _outputs(a)
    rb, tb = _outputs(b)
    if ra != rb:
        diff = [k for k in sorted(set(ra) | set(rb)) if ra.get(k) != rb.get(k)]
        pytest.fail(f"report.json differs in {diff}")
    assert (ta is None) == (tb is None), "trajectory.npz written by one run only"
    if ta is not None:
        assert sorted(ta) == sorted(tb)
        for k in ta:
            assert ta[k].dtype == tb[k].dtype and ta[k].shape == tb[k].shape, k
            assert ta[k].tobytes() == tb[k].tobytes(), f"trajectory.npz[{k!r}] differs"


@pytest.fixture(scope="module")
def normal_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("normal")
    return out, _run(out)


def _unshare_or_skip() -> str:
    unshare = shutil.which("unshare")
    if unshare is None:
        pytest.skip("unshare (util-linux) is not installed: cannot run without a network")
    probe = subprocess.run([unshare, "-n", "true"], capture_output=True, text=True, timeout=30)
    if probe.returncode != 0:
        pytest.skip(f"unshare -n cannot create a network namespace here (needs root or user "
                    f"namespaces): {probe.stderr.strip()}")
    return unshare


def test_namespace_has_no_network():
    """The namespace really has no route (else the offline test below proves nothing)."""
    unshare = _unshare_or_skip()
    proc = subprocess.run([unshare, "-n", sys.executable, "-c", PROBE], capture_output=True,
                          text=True, timeout=30)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_offline_run_matches_the_normal_run(normal_run, tmp_path):
    unshare = _unshare_or_skip()
    out, proc = normal_run
    offline = _run(tmp_path / "offline", prefix=(unshare, "-n"))
    assert offline.returncode == proc.returncode, offline.stdout + offline.stderr
    assert (out / "trajectory.npz").exists(), "the plan is expected to be feasible"
    _assert_same(out, tmp_path / "offline")


def test_two_runs_are_identical(normal_run, tmp_path):
    out, proc = normal_run
    again = _run(tmp_path / "again")
    assert again.returncode == proc.returncode
    _assert_same(out, tmp_path / "again")


def test_comparison_can_fail(normal_run, tmp_path):
    """The comparison notices a one-ulp change in the trajectory and a changed report value."""
    out, _ = normal_run
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    _assert_same(out, copy)
    with np.load(copy / "trajectory.npz") as z:
        arrays = {k: np.array(z[k]) for k in z.files}
    arrays["q"][len(arrays["q"]) // 2, 3] = np.nextafter(arrays["q"][len(arrays["q"]) // 2, 3],
                                                         np.inf)
    np.savez_compressed(copy / "trajectory.npz", **arrays)
    with pytest.raises(AssertionError, match="q"):
        _assert_same(out, copy)
    shutil.copy(out / "trajectory.npz", copy / "trajectory.npz")
    report = json.loads((copy / "report.json").read_text())
    report["timings_s"] = {"total": 1e9}  # wall time: ignored
    (copy / "report.json").write_text(json.dumps(report))
    _assert_same(out, copy)
    report["alpha"] = (report.get("alpha") or 0) + 1
    (copy / "report.json").write_text(json.dumps(report))
    with pytest.raises(pytest.fail.Exception, match="alpha"):
        _assert_same(out, copy)
