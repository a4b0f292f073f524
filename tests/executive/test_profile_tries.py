"""tools/profile_tries.py: its rest-to-rest bound against a simulated fastest motion, the
branch-and-bound count, and its stage clock's nesting."""

from __future__ import annotations

import importlib.util
import sys

import numpy as np
import pytest

from ..conftest import REPO


def _tool(name: str):
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


prof = _tool("profile_tries")


def _fastest(d: float, v: float, a: float, dt: float = 1e-5) -> float:
    """Time of the fastest rest-to-rest move over ``d`` within ``v`` and ``a``, simulated:
    full acceleration until braking at full deceleration just stops at ``d``."""
    x = s = t = 0.0
    while True:
        if d - x <= s * s / (2 * a) + 1e-12:  # brake
            return t + s / a
        s = min(v, s + a * dt)
        x += s * dt
        t += dt


@pytest.mark.parametrize("d", [0.01, 0.3, 1.0, 2.5])
def test_rest_to_rest_bound_is_the_fastest_single_joint_move(d):
    v, a = 2.0, 5.0  # the top speed is reached from d = v^2 / a = 0.8 on
    assert prof.rest_to_rest_bound(np.array([d]), [v], [a]) == pytest.approx(
        _fastest(d, v, a), abs=1e-3)


def test_rest_to_rest_bound_takes_the_slowest_joint():
    v, a = np.array([2.0, 1.0]), np.array([5.0, 5.0])
    dq = np.array([-1.0, 1.0])  # the same travel, the second joint half as fast
    assert prof.rest_to_rest_bound(dq, v, a) == pytest.approx(1.0 / 1.0 + 1.0 / 5.0)
    assert prof.rest_to_rest_bound(np.zeros(2), v, a) == 0.0


def test_prunable_counts_tries_whose_bound_reaches_the_best_before():
    groups = [[(3.0, 2.5, 0.1), (2.8, 3.1, 0.2), (3.5, 2.8, 0.4), (3.2, 2.7, 0.8)],
              [(4.0, 3.0, 1.0)]]
    # 3.1 >= 3.0: pruned (its 2.8 is never known: the best stays 3.0); 2.8 and 2.7 < 3.0:
    # made; nothing is before a group's first
    n, cpu = prof.prunable(groups)
    assert (n, cpu) == (1, pytest.approx(0.2))


def test_stage_clock_counts_a_nested_call_of_its_label_once():
    clock = prof.StageClock()
    calls = []

    def inner():
        calls.append("inner")
        return 1

    inner_t = clock.timed("a", inner)

    def outer():
        return inner_t() + clock.timed("b", inner)()

    assert clock.timed("a", outer)() == 2
    assert clock.calls == {"a": 1, "b": 1} and calls == ["inner", "inner"]
