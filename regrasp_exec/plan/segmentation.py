"""Demonstration -> plan skeleton: split a recorded pose trajectory into constant screws.

After Mahalingam & Chakraborty (ICRA 2023): a segment [i, j] is grown while every
intermediate pose stays within a position tolerance and an orientation tolerance
(quaternion distance) of the ScLERP between the segment's end poses. The plan
written has one ``pose`` motion per segment.

A demonstration is a CSV file with the header ``t,x,y,z,qw,qx,qy,qz`` (object
poses in the robot base frame; time in s, positions in m, unit quaternions).
"""

from __future__ import annotations

import csv
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..exceptions import DemoError, PlanError

logger = logging.getLogger(__name__)

__all__ = ["Demo", "Segmentation", "load_demo", "segment_poses", "segment_demo_to_plan"]

COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
UNIT_TOL = 1e-3  # |q| must be 1 within this


@dataclass(frozen=True, eq=False)
class Demo:
    """A demonstration: times (T,) and object poses (T,4,4) in the robot base frame."""

    path: Path
    t: np.ndarray
    poses: np.ndarray
    quats: np.ndarray  # (T,4) w, x, y, z


@dataclass(frozen=True, eq=False)
class Segmentation:
    """Constant-screw segments of a demonstration.

    Attributes:
        breaks: Sample indices of the segment ends, starting with 0 (len = segments + 1).
        max_pos_dev: Largest position deviation from the segment's ScLERP, per segment (m).
        max_rot_dev: Largest quaternion distance from it, per segment.
    """

    breaks: tuple[int, ...]
    max_pos_dev: tuple[float, ...]
    max_rot_dev: tuple[float, ...]
    samples: int

    @property
    def segments(self) -> int:
        return len(self.breaks) - 1


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _matrix_to_quat(R: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    q = pin.Quaternion(R)  # x, y, z, w storage
    out = np.array([q.w, q.x, q.y, q.z])
    return out if out[0] >= 0 else -out


def quat_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance between unit quaternions, blind to the double cover: min(|a - b|, |a + b|)."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    return np.minimum(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def load_demo(path: str | Path) -> Demo:
    """Read and validate a demonstration CSV.

    Raises:
        DemoError: Missing file or column, a non-number, NaN, a non-unit quaternion,
            time not strictly increasing, fewer than 2 rows; naming the row and column.
    """
    path = Path(path)
    if not path.is_file():
        raise DemoError(path, "", "an existing CSV file")
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise DemoError(path, "", f"a header {','.join(COLUMNS)} and at least 2 rows")
    header = [c.strip() for c in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise DemoError(path, "header", f"columns {','.join(COLUMNS)}; missing {','.join(missing)}",
                        ",".join(header))
    idx = [header.index(c) for c in COLUMNS]
    data = np.empty((len(rows) - 1, len(COLUMNS)))
    for r, row in enumerate(rows[1:], start=2):
        for k, (c, i) in enumerate(zip(COLUMNS, idx)):
            where = f"line {r}, column {c}"
            if i >= len(row):
                raise DemoError(path, where, "a number", "nothing")
            try:
                v = float(row[i])
            except ValueError:
                raise DemoError(path, where, "a number", row[i]) from None
            if not math.isfinite(v):
                raise DemoError(path, where, "a finite number", row[i])
            data[r - 2, k] = v
    if len(data) < 2:
        raise DemoError(path, "", "at least 2 rows of poses", len(data))
    t = data[:, 0]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if len(bad):
        raise DemoError(path, f"line {bad[0] + 3}, column t", "time strictly increasing",
                        float(t[bad[0] + 1]))
    quats = data[:, 4:8]
    norms = np.linalg.norm(quats, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > UNIT_TOL)
    if len(bad):
        raise DemoError(path, f"line {bad[0] + 2}, columns qw..qz",
                        f"a unit quaternion (norm 1 within {UNIT_TOL})", float(norms[bad[0]]))
    quats = quats / norms[:, None]
    poses = np.tile(np.eye(4), (len(t), 1, 1))
    for k, q in enumerate(quats):
        poses[k, :3, :3] = _quat_to_matrix(q)
    poses[:, :3, 3] = data[:, 1:4]
    return Demo(path, t, poses, quats)


def _deviation(poses: np.ndarray, quats: np.ndarray, i: int, j: int, n_tau: int = 256):
    """Largest position / quaternion deviation of poses i..j from the ScLERP between i and j.

    Each intermediate pose is compared with the closest point of the ScLERP curve
    (sampled at ``n_tau`` values of its parameter), so a demonstration's changing
    speed along the screw does not count as a deviation.
    """
    import pinocchio as pin

    if j - i < 2:
        return 0.0, 0.0
    A, B = pin.SE3(poses[i]), pin.SE3(poses[j])
    xi = pin.log6(A.inverse() * B).vector
    taus = np.linspace(0.0, 1.0, n_tau)
    curve = [A * pin.exp6(tau * xi) for tau in taus]
    cp = np.array([c.translation for c in curve])
    cq = np.array([_matrix_to_quat(c.rotation) for c in curve])
    P = poses[i + 1 : j, :3, 3]
    Q = quats[i + 1 : j]
    d = np.linalg.norm(P[:, None, :] - cp[None, :, :], axis=2)  # (K, n_tau)
    k = np.argmin(d, axis=1)
    pos_dev = float(np.max(d[np.arange(len(P)), k]))
    rot_dev = float(np.max(quat_distance(cq[k], Q)))
    return pos_dev, rot_dev


def _refine_breaks(poses, quats, breaks: list[int], window: int = 60) -> list[int]:
    """Move each inner break to where the worse of its two segments deviates least.

    The greedy growth runs past a true break while the next screw starts slowly;
    this pulls every break back to the pose that best splits the two screws.
    """
    breaks = list(breaks)
    for b in range(1, len(breaks) - 1):
        lo, hi = breaks[b - 1] + 1, breaks[b + 1] - 1

        def cost(c: int, a: int = breaks[b - 1], z: int = breaks[b + 1]) -> float:
            p1, r1 = _deviation(poses, quats, a, c)
            p2, r2 = _deviation(poses, quats, c, z)
            return max(p1 / 0.015 + r1 / 0.15, p2 / 0.015 + r2 / 0.15)

        coarse = range(max(lo, breaks[b] - window), min(hi, breaks[b] + window) + 1, 4)
        best = min(coarse, key=cost, default=breaks[b])
        fine = range(max(lo, best - 3), min(hi, best + 3) + 1)
        breaks[b] = min(fine, key=cost, default=best)
    return breaks


def segment_poses(poses: np.ndarray, quats: np.ndarray, pos_tol: float = 0.015,
                  rot_tol: float = 0.15) -> Segmentation:
    """Greedy constant-screw segmentation of a pose sequence.

    Grows each segment from its start as far as every intermediate pose stays
    within ``pos_tol`` (m) and ``rot_tol`` (quaternion distance) of the ScLERP
    between the segment's end poses; then starts the next segment there.
    """
    n = len(poses)
    breaks, pdev, rdev = [0], [], []
    i = 0
    while i < n - 1:
        j = i + 1
        # exponential then binary search on the segment end (deviation grows with the span)
        good = j
        step = 1
        while good + step <= n - 1:
            cand = good + step
            pd, rd = _deviation(poses, quats, i, cand)
            if pd <= pos_tol and rd <= rot_tol:
                good = cand
                step *= 2
            else:
                break
        lo, hi = good, min(good + step, n - 1)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            pd, rd = _deviation(poses, quats, i, mid)
            if pd <= pos_tol and rd <= rot_tol:
                lo = mid
            else:
                hi = mid
        # a final linear check from the found end (the deviation is not strictly monotone)
        j = lo
        while j + 1 <= n - 1:
            pd, rd = _deviation(poses, quats, i, j + 1)
            if pd <= pos_tol and rd <= rot_tol:
                j += 1
            else:
                break
        breaks.append(j)
        i = j
    breaks = _refine_breaks(poses, quats, breaks)
    for a, b in zip(breaks[:-1], breaks[1:]):
        pd, rd = _deviation(poses, quats, a, b)
        pdev.append(pd)
        rdev.append(rd)
    return Segmentation(tuple(breaks), tuple(pdev), tuple(rdev), n)


def _rpy_deg(R: np.ndarray) -> list[float]:
    from .parse import matrix_to_rpy

    return [round(math.degrees(a), 4) for a in matrix_to_rpy(R)]


def _pose_yaml(M: np.ndarray) -> dict:
    return {"xyz": [round(float(v), 5) for v in M[:3, 3]], "rpy_deg": _rpy_deg(M[:3, :3])}


def segment_demo_to_plan(demo_path: str | Path, object_path: str | Path, out_path: str | Path,
                         pos_tol: float = 0.015, rot_tol: float = 0.15,
                         name: str | None = None) -> Segmentation:
    """Segment a demonstration and write a plan with one ``pose`` motion per segment.

    Args:
        demo_path: Demonstration CSV.
        object_path: YAML with what a plan's ``object:`` key holds (its ``pose`` comes from
            the demonstration's first row).
        out_path: Plan YAML to write (validated by loading it back).
        pos_tol: Position tolerance (m).
        rot_tol: Orientation tolerance (quaternion distance).
        name: Plan name (default: the output file's stem).

    Raises:
        DemoError, PlanError: Bad demonstration or object file, or a plan that does not validate.
    """
    import yaml

    if not (pos_tol > 0 and rot_tol > 0):
        raise DemoError(demo_path, "--pos-tol/--rot-tol", "positive tolerances", (pos_tol, rot_tol))
    demo = load_demo(demo_path)
    object_path = Path(object_path)
    try:
        obj = yaml.safe_load(object_path.read_text())
    except FileNotFoundError:
        raise PlanError(object_path, "", "an existing object YAML file") from None
    except yaml.YAMLError as e:
        raise PlanError(object_path, "", f"valid YAML ({e})") from None
    if not isinstance(obj, dict):
        raise PlanError(object_path, "", "a mapping with the keys of a plan's object:", obj)
    obj = dict(obj.get("object", obj))
    if "pose" in obj:
        raise PlanError(object_path, "pose", "no pose: it comes from the demonstration's first row")
    out_path = Path(out_path)
    if obj.get("cloud"):
        cloud = Path(obj["cloud"])
        if not cloud.is_absolute():
            cloud = (object_path.parent / cloud).resolve()
        obj["cloud"] = str(Path(_relpath(cloud, out_path.parent)))
    seg = segment_poses(demo.poses, demo.quats, pos_tol, rot_tol)
    if obj.get("shape") != "cloud":
        obj["pose"] = _pose_yaml(demo.poses[0])
    plan = {
        "name": name or out_path.stem,
        "robot": "panda",
        "object": obj,
        "motions": [{"pose": _pose_yaml(demo.poses[b])} for b in seg.breaks[1:]],
    }
    out_path.parent.mkdir(parents=True, exist_ok=True)
    header = (f"# Plan skeleton segmented from {Path(demo_path).name} by `regrasp segment`\n"
              f"# ({seg.segments} constant screws, pos_tol {pos_tol} m, rot_tol {rot_tol};"
              f" segment ends at samples {list(seg.breaks)})\n")
    out_path.write_text(header + yaml.safe_dump(plan, sort_keys=False))
    from .parse import load_plan

    load_plan(out_path)  # what we write must be a valid plan
    logger.info("segmented %s into %d screws", demo_path, seg.segments)
    return seg


def _relpath(target: Path, start: Path) -> str:
    import os

    return os.path.relpath(target, start.resolve())
