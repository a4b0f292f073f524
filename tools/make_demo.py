#!/usr/bin/env python3
"""Make the shipped pouring demonstration: known constant screws plus sensor-like noise.

Writes plans/demos/pringles_pour_demo.csv (object poses at 100 Hz, header
t,x,y,z,qw,qx,qy,qz), plans/demos/pringles.yaml (the object, as a plan's
``object:`` key holds it) and plans/demos/pringles_pour_demo.truth.yaml (the
screws and end poses it was made from, for the tests).

The demonstration: a Pringles can standing at (0.5, -0.1) is lifted 0.12 m,
carried 0.15 m toward +y, and poured by 100 deg about a horizontal axis through
its rim. Each screw follows a minimum-jerk time profile (a hand slows down
between motions); positions get 0.8 mm and orientations 0.3 deg of noise.

Usage: python tools/make_demo.py [--out plans/demos] [--seed 0]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

RADIUS, HEIGHT, MASS = 0.0375, 0.25, 0.205


def rotation_screw(axis, point, angle):
    """Twist (Pinocchio order: v, w) of a rotation by ``angle`` about the line (axis, point)."""
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([-np.cross(u, point), u]) * angle


def translation_screw(direction, distance):
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    return np.concatenate([d * distance, np.zeros(3)])


def min_jerk(s):
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def make(seed: int = 0, rate: float = 100.0):
    rng = np.random.default_rng(seed)
    g = np.eye(4)
    g[:3, 3] = [0.5, -0.1, HEIGHT / 2]
    poses, truth = [g.copy()], []
    segments = [
        ("pickup", translation_screw([0, 0, 1], 0.12), 1.5),
        ("carry", translation_screw([0, 1, 0], 0.15), 1.8),
    ]
    for name, xi, dur in segments:
        start = poses[-1]
        n = int(dur * rate)
        for k in range(1, n + 1):
            poses.append(pin.exp6(xi * min_jerk(k / n)).homogeneous @ start)
        truth.append({"name": name, "end": poses[-1].tolist()})
    # pour: rotate about a horizontal axis (-x) through the rim on the +y side of the can top
    top = poses[-1][:3, 3] + np.array([0.0, RADIUS, HEIGHT / 2])
    xi = rotation_screw([-1, 0, 0], top, np.deg2rad(100))
    start = poses[-1]
    n = int(2.5 * rate)
    for k in range(1, n + 1):
        poses.append(pin.exp6(xi * min_jerk(k / n)).homogeneous @ start)
    truth.append({"name": "pour", "end": poses[-1].tolist()})
    poses = np.array(poses)
    t = np.arange(len(poses)) / rate
    rows = []
    for ti, M in zip(t, poses):
        p = M[:3, 3] + rng.normal(0, 0.0008, 3)
        dR = pin.exp3(rng.normal(0, np.deg2rad(0.3), 3))
        q = pin.Quaternion(M[:3, :3] @ dR)
        qv = np.array([q.w, q.x, q.y, q.z])
        qv = qv if qv[0] >= 0 else -qv
        rows.append([ti, *p, *(qv / np.linalg.norm(qv))])
    return np.array(rows), truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "plans" / "demos")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rows, truth = make(args.seed)
    csv = args.out / "pringles_pour_demo.csv"
    np.savetxt(csv, rows, delimiter=",", header="t,x,y,z,qw,qx,qy,qz", comments="",
               fmt=["%.3f"] + ["%.6f"] * 7)
    obj = {"shape": "cylinder", "size": [RADIUS, HEIGHT], "mass": MASS}
    (args.out / "pringles.yaml").write_text(
        "# The object of the pouring demonstration (a plan's object: key, without pose)\n"
        + yaml.safe_dump(obj, sort_keys=False))
    (args.out / "pringles_pour_demo.truth.yaml").write_text(
        "# The constant screws the demonstration was made from (tools/make_demo.py)\n"
        + yaml.safe_dump({"seed": args.seed, "segments": truth}, sort_keys=False))
    print(f"wrote {csv} ({len(rows)} poses, {len(truth)} screws)")


if __name__ == "__main__":
    main()
