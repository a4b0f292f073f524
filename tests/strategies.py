"""Hypothesis strategies shared by the Lie-group property tests."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from regrasp_exec.plan.parse import PoseSpec

unit = st.tuples(*[st.floats(-1, 1) for _ in range(3)]).filter(lambda v: np.linalg.norm(v) > 0.1)


def vectors(bound: float):
    """3-vectors with components in [-bound, bound]."""
    return st.tuples(*[st.floats(-bound, bound) for _ in range(3)])


def poses(bound: float = 1.0):
    """Rigid transforms (4x4): any roll/yaw, pitch within +-1.5 rad, positions within +-bound."""
    return st.builds(
        lambda rpy, xyz: PoseSpec(tuple(xyz), tuple(rpy)).matrix(),
        st.tuples(st.floats(-np.pi, np.pi), st.floats(-1.5, 1.5), st.floats(-np.pi, np.pi)),
        vectors(bound),
    )
