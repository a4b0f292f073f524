"""grasps/torsion.py: the torque about the closing line a grasp must hold against the
table's friction and the object's weight, checked against the closed form of an upright
box held by a horizontal closing line (table friction at the bottom face's centre, the
weight on the line through the centre: no torque)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from regrasp_exec.grasps.torsion import prefer_holding, torsion_capacity, torsion_demand

EXT = (0.06, 0.06, 0.24)  # upright box on the table (z up), its centre 0.12 m up
M, MU_T = 0.2, 0.3


def _grasp(height_above_centre: float, off_axis: float = 0.0) -> np.ndarray:
    """TCP in the box frame: approach -x (from the +x side), closing line along the box's y."""
    objMtcp = np.eye(4)
    objMtcp[:3, :3] = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    objMtcp[:3, 3] = [off_axis, 0.0, height_above_centre]
    return objMtcp


def _upright() -> np.ndarray:
    oMobj = np.eye(4)
    oMobj[:3, 3] = [0.5, 0.0, 0.12]
    return oMobj


def test_demand_on_the_table_is_the_friction_times_the_height():
    for h in (0.0, 0.05, 0.09):
        d = torsion_demand(_grasp(h), [_upright()], EXT, M, MU_T, 0.0)
        # friction mu m g at the bottom face's centre, (0.12 + h) below the closing line
        assert d == pytest.approx(MU_T * M * 9.81 * (0.12 + h), rel=1e-9)


def test_demand_in_the_air_is_the_weight_off_the_line():
    lifted = _upright()
    lifted[2, 3] += 0.05
    # upright in the air: the centre of mass right under the closing line
    assert torsion_demand(_grasp(0.05), [lifted], EXT, M, MU_T, 0.0) == pytest.approx(0.0, abs=1e-12)
    # tilted by 0.5 rad about the closing line: the centre 0.05 sin(0.5) m off it sideways
    tilted = lifted.copy()
    c, s = np.cos(0.5), np.sin(0.5)
    tilted[:3, :3] = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # about the box's y
    d = torsion_demand(_grasp(0.05), [tilted], EXT, M, MU_T, 0.0)
    assert d == pytest.approx(M * 9.81 * 0.05 * np.sin(0.5), rel=1e-9)


@dataclass(frozen=True)
class _Cand:
    name: str
    objMtcp: np.ndarray


def test_prefer_holding_moves_the_high_grasps_behind_keeping_the_order():
    cap = torsion_capacity(0.4, 0.0069, 70.0)
    assert cap == pytest.approx(2 * 0.4 * 0.0069 * 70.0)
    cands = [_Cand("high", _grasp(0.10)), _Cand("low", _grasp(-0.06)),
             _Cand("mid", _grasp(0.0)), _Cand("higher", _grasp(0.11))]
    # 0.25 cap = 0.0966 N m: mu m g (0.12 + h) <= that for h <= 0.044 m
    out, moved = prefer_holding(cands, [_upright()], EXT, M, MU_T, 0.0, cap)
    assert [c.name for c in out] == ["low", "mid", "high", "higher"]
    assert moved == 2
