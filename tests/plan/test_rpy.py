"""Roll-pitch-yaw conversions of plan poses (regrasp_exec.plan.parse)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from regrasp_exec.plan.parse import matrix_to_rpy, rpy_to_matrix

angle = st.floats(-np.pi, np.pi, allow_nan=False)


@settings(derandomize=True, max_examples=200)
@given(angle, st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3), angle)
def test_rpy_round_trip(r, p, y):
    R = rpy_to_matrix((r, p, y))
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(rpy_to_matrix(matrix_to_rpy(R)), R, atol=1e-9)


def test_gimbal_lock_keeps_the_rotation():
    R = rpy_to_matrix((0.3, np.pi / 2, -0.2))
    assert np.allclose(rpy_to_matrix(matrix_to_rpy(R)), R, atol=1e-9)


def test_fixed_axes_convention():
    # yaw 90 deg turns x into y; roll 90 deg turns y into z
    assert np.allclose(rpy_to_matrix((0, 0, np.pi / 2)) @ [1, 0, 0], [0, 1, 0])
    assert np.allclose(rpy_to_matrix((np.pi / 2, 0, 0)) @ [0, 1, 0], [0, 0, 1])
