"""timing/memo.py: a result is taken again only for the same values (and the same owner),
handed out as a copy, and the memoized phase functions give what they compute."""

from __future__ import annotations

import numpy as np

from regrasp_exec.timing.memo import by_value


def test_a_result_is_taken_again_only_for_the_same_values():
    calls = []

    @by_value(2)
    def f(x, scale=1.0):
        calls.append(1)
        return np.asarray(x) * scale

    a = np.arange(6.0).reshape(2, 3)
    r1 = f(a)
    r1[0, 0] = 99.0  # the caller's copy
    assert np.array_equal(f(a.copy()), a) and len(calls) == 1
    assert np.array_equal(f(a, scale=2.0), 2 * a) and len(calls) == 2
    assert np.array_equal(f(a.reshape(3, 2)), a.reshape(3, 2)) and len(calls) == 3  # shape
    assert np.array_equal(f(a.astype(np.float32)), a) and len(calls) == 4  # type
    b = a.copy()
    b[1, 2] = np.nextafter(b[1, 2], 10.0)
    f(b)
    assert len(calls) == 5  # one ulp apart
    f(a)
    assert len(calls) == 6  # the oldest went (size 2)
    f([1.0, 2.0])
    f([1.0, 2.0])
    assert len(calls) == 8  # a list is not keyed: computed each time


def test_the_owner_is_keyed_by_identity():
    calls = []

    class Owner:
        pass

    @by_value(4, owner=True)
    def g(owner, x):
        calls.append(owner)
        return float(x.sum())

    o1, o2, x = Owner(), Owner(), np.ones(3)
    assert g(o1, x) == g(o1, x) == g(o2, x) == 3.0
    assert calls == [o1, o2]


def test_the_memoized_phase_functions_give_what_they_compute(panda):
    from regrasp_exec.timing.phase_timing import screw_breaks
    from regrasp_exec.timing.phases import fk_tcp, path_error
    from regrasp_exec.timing.torque import TorqueBound, torque_bound

    rng = np.random.default_rng(9)
    q = rng.uniform(panda.q_min, panda.q_max, (30, 7))
    q2 = q + rng.normal(0.0, 0.01, q.shape)
    for fn, args in ((fk_tcp, (panda, q)), (screw_breaks, (fk_tcp(panda, q),)),
                     (path_error, (fk_tcp(panda, q2), fk_tcp(panda, q))),
                     (TorqueBound.fractions, (torque_bound(panda), q, q2, q))):
        want = fn.__wrapped__(*args)
        for _ in range(2):
            got = fn(*[a.copy() if isinstance(a, np.ndarray) else a for a in args])
            if isinstance(want, np.ndarray):
                assert np.array_equal(got, want)
            else:
                assert got == want


def test_fk_tcp_is_pinocchios_placement_sample_by_sample(panda):
    import pinocchio as pin

    from regrasp_exec.timing.phases import fk_tcp

    q = np.random.default_rng(2).uniform(panda.q_min, panda.q_max, (25, 7))
    model = panda.model
    data = model.createData()
    want = []
    for qk in q:
        full = pin.neutral(model)
        full[panda.arm_q_idx] = qk
        pin.forwardKinematics(model, data, full)
        want.append(pin.updateFramePlacement(model, data, panda.tcp_frame_id).homogeneous)
    assert np.array_equal(fk_tcp(panda, q), np.array(want))
