"""The retries of a grasp on other ways in and out (executive/ways.py), on a stand-in for one
grasp attempt: which ways and distances are tried, in which order, what is recorded, and that
a grasp no way serves keeps its screened ways."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from regrasp_exec.exceptions import MotionFailure
from regrasp_exec.executive.forked import can_fork
from regrasp_exec.executive.tries import _Tries
from regrasp_exec.executive.ways import SHORT_BACK_M, ByGrasp
from regrasp_exec.grasps.grasp_screen import EXIT_WAYS


class _Loop(_Tries):
    """The retry logic with ``try_grasp`` replaced: it works only on ``self.works``."""

    def __init__(self, works, workers=1):
        self.exits, self.backs, self.other_ways, self.calls = ByGrasp(), ByGrasp(), [], []
        self.works = works
        self.options = SimpleNamespace(workers=workers)
        self.attempts, self.transit_methods, self.seed_uses = [], [], 0
        self.forked_tries = [0, 0]

    def try_grasp(self, gi, group, cand, q_cur, release=True, lead=None):
        ways = self.exits.get(cand, (0, 0))
        full = float(np.linalg.norm(cand.objMpre[:3, 3] - cand.objMtcp[:3, 3]))
        backs = self.backs.get(cand, (full, full))
        self.calls.append((ways, backs))
        if self.works(ways, backs):
            return ("phases", None, None, None)
        return MotionFailure("approach", "collision", tuple(group), None, "stand-in")


def _grasp():
    pre = np.eye(4)
    pre[2, 3] = -0.1
    return SimpleNamespace(objMtcp=np.eye(4), objMpre=pre, cand_index=7)


def test_a_failed_approach_is_tried_on_the_other_ways_in_then_shorter():
    cand = _grasp()
    loop = _Loop(lambda ways, backs: ways[0] == 1 and backs[0] == SHORT_BACK_M)
    loop.exits[cand] = (0, 2)
    first = MotionFailure("approach", "collision", (0,), None, "screened way")
    out = loop._other_ways(0, (0,), cand, None, True, None, first)
    assert out == ("phases", None, None, None)
    # the full distance on ways 1, 2, 3 first, then the short one from way 0; the way out kept
    assert loop.calls == [((1, 2), (0.1, 0.1)), ((2, 2), (0.1, 0.1)), ((3, 2), (0.1, 0.1)),
                          ((0, 2), (SHORT_BACK_M, 0.1)), ((1, 2), (SHORT_BACK_M, 0.1))]
    assert loop.other_ways == [{"group": [0], "candidate": 7, "failed": "approach: collision",
                                 "way_in": EXIT_WAYS[1], "way_out": EXIT_WAYS[2],
                                 "distance_in_m": SHORT_BACK_M, "distance_out_m": 0.1}]


def test_a_failed_retreat_changes_only_the_way_out():
    cand = _grasp()
    loop = _Loop(lambda ways, backs: ways[1] == 3)
    loop.exits[cand] = (2, 0)
    failure = MotionFailure("retreat", "singularity", (1,), None, "screened way")
    assert loop._other_ways(0, (1,), cand, None, True, None, failure) == ("phases", None, None,
                                                                           None)
    assert [c[0] for c in loop.calls] == [(2, 1), (2, 2), (2, 3)]
    assert loop.other_ways[0]["way_out"] == EXIT_WAYS[3]


def test_no_way_keeps_the_screened_one_and_the_failure():
    cand = _grasp()
    loop = _Loop(lambda ways, backs: False)
    loop.exits[cand] = (1, 1)
    failure = MotionFailure("approach", "unreachable", (0,), None, "screened way")
    assert loop._other_ways(0, (0,), cand, None, True, None, failure) is failure
    assert len(loop.calls) == 2 * len(EXIT_WAYS) - 1
    assert loop.exits[cand] == (1, 1) and cand not in loop.backs
    assert loop.other_ways == []


def test_a_retreat_is_not_retried_when_the_robot_keeps_holding():
    cand = _grasp()
    loop = _Loop(lambda ways, backs: True)
    failure = MotionFailure("retreat", "collision", (0,), None, "held at the end")
    assert loop._other_ways(0, (0,), cand, None, False, None, failure) is failure
    assert loop.calls == []


@pytest.mark.skipif(not can_fork(), reason="no os.fork on this platform")
@pytest.mark.parametrize("works_at", [0, 3, 4, None])
def test_two_workers_try_the_other_ways_to_the_same_end(works_at):
    """With the next way tried in a forked child meanwhile: the same way is found (the first
    in the order), the same record, the same ways kept."""
    def works(ways, backs):
        return works_at is not None and (ways, backs) == order[works_at]

    order = [((1, 2), (0.1, 0.1)), ((2, 2), (0.1, 0.1)), ((3, 2), (0.1, 0.1)),
             ((0, 2), (SHORT_BACK_M, 0.1)), ((1, 2), (SHORT_BACK_M, 0.1))]
    ends = []
    for workers in (1, 2):
        cand = _grasp()
        loop = _Loop(works, workers=workers)
        loop.exits[cand] = (0, 2)
        first = MotionFailure("approach", "collision", (0,), None, "screened way")
        out = loop._other_ways(0, (0,), cand, None, True, None, first)
        ends.append((str(out), loop.other_ways, loop.exits[cand],
                     loop.backs.get(cand)))
        calls = len(loop.calls)  # in this process
    if works_at != 0:
        assert loop.forked_tries[0] >= 1  # some ways came from a child
        needed = len(order) + 2 if works_at is None else works_at + 1  # 7 ways in all
        assert calls <= (needed + 1) // 2  # every other one in this process
    assert ends[0] == ends[1]


def test_each_hand_check_of_a_grasp_is_made_once_and_decides_the_same(tmp_path, monkeypatch):
    """With obstacles, the ways in and out (``_clear_ways``) and the angle search's check
    (``_hand_clear``) of the same grasps share their hand checks (``_way_hit``,
    ``_carry_hit``): the same ways, verdicts and evidence as with every check made afresh,
    with fewer checks."""
    import importlib.util

    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.executive.planner import _MotionPlanner
    from regrasp_exec.grasps import hand_check
    from regrasp_exec.plan.parse import load_plan

    from ..conftest import REPO

    spec = importlib.util.spec_from_file_location("bench_obstacles",
                                                  REPO / "tools" / "bench_obstacles.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    plan = load_plan(bench.cluttered(REPO / "plans" / "cheezit_pivot3.yaml", tmp_path))
    st = grasp_stages(plan, RunOptions(), {})
    calls = []
    real = hand_check.hand_path_hit

    def counted(*args, **kwargs):
        calls.append(args[5])  # the phase
        return real(*args, **kwargs)

    monkeypatch.setattr(hand_check, "hand_path_hit", counted)
    group, opts = tuple(st.executed.groups[0]), st.grasps[0]
    shared = _MotionPlanner(st, RunOptions(workers=1), None)
    grasps = shared._screen(group, shared._ordered(group, opts))[:24]
    afresh = _MotionPlanner(st, RunOptions(workers=1), None)
    afresh._screen(group, afresh._ordered(group, opts))
    out = {}
    for name, planner in (("shared", shared), ("afresh", afresh)):
        calls.clear()
        verdicts = []
        for c in grasps:
            for check in ("ways", "clear"):
                if name == "afresh":
                    planner.hand_hits.clear()
                verdicts.append(planner._clear_ways(group, c, True) if check == "ways" else
                                planner._hand_clear(group, c.objMtcp, int(c.cand_index), c))
        out[name] = (verdicts, [str(f) for f in planner.no_way.get(group, [])], len(calls))
    assert out["shared"][:2] == out["afresh"][:2]
    assert any(v is None for v in out["shared"][0][::2])  # some grasp has no clear way
    # and some whose first way in is not clear: another one is found
    assert any(v is not None and v[0] != (0, 0) for v in out["shared"][0][::2])
    assert out["shared"][2] < out["afresh"][2], (out["shared"][2], out["afresh"][2])


class _Hopeless(_Loop):
    """:class:`_Loop` whose failures say which other ways fail the same (``same_on``)."""

    def __init__(self, phase, same_on):
        super().__init__(lambda ways, backs: False)
        self.phase, self.same_on = phase, same_on

    def try_grasp(self, gi, group, cand, q_cur, release=True, lead=None):
        super().try_grasp(gi, group, cand, q_cur, release, lead)
        return MotionFailure(self.phase, "collision", tuple(group), None, "stand-in",
                             self.same_on)


def test_a_way_out_decided_before_the_retreat_ends_the_ways_out():
    """A retreat's other ways change only the path after the carry: a try whose failure was
    decided before it (``same_on`` "ways out": plan_carry's forward build stopped at an
    empty layer there) ends them; on the ways in such a failure says nothing."""
    cand = _grasp()
    loop = _Hopeless("carry", "ways out")
    failure = MotionFailure("retreat", "collision", (0,), None, "the screened way out")
    assert loop._other_ways(0, (0,), cand, None, True, None, failure) is failure
    assert loop.calls == [((0, 1), (0.1, 0.1))]  # the first other way out, then no more
    assert loop.exits[cand] == (0, 0) and cand not in loop.backs

    cand = _grasp()
    loop = _Hopeless("carry", "ways out")
    failure = MotionFailure("approach", "collision", (0,), None, "the screened way in")
    assert loop._other_ways(0, (0,), cand, None, True, None, failure) is failure
    assert len(loop.calls) == 2 * len(EXIT_WAYS) - 1  # every other way in


@pytest.mark.parametrize("phase", ["approach", "retreat"])
def test_a_failure_every_way_shares_ends_the_other_ways(phase):
    """A failure at a pose every way in and out shares (``same_on`` "every way": the hand
    at the grasp or the release) ends the other ways, and when the screened way's own
    failure is one, none is tried."""
    cand = _grasp()
    loop = _Hopeless(phase, "every way")
    first = MotionFailure(phase, "collision", (0,), None, "the screened way")
    assert loop._other_ways(0, (0,), cand, None, True, None, first) is first
    assert len(loop.calls) == 1
    loop = _Hopeless(phase, None)
    shared = MotionFailure(phase, "collision", (0,), None, "the screened way", "every way")
    assert loop._other_ways(0, (0,), _grasp(), None, True, None, shared) is shared
    assert loop.calls == []


def test_the_hand_in_the_object_at_the_grasp_fails_every_way():
    """``_hand_at_grasp`` marks an approach's failure "every way" when the hand, as the
    arm holds it at the grasp, misses its requirement there (every way in ends at that TCP
    pose): not with the fingers opened past the box's width, and so with the fingers 2 mm
    inside each of its faces."""
    from regrasp_exec.executive import RunOptions
    from regrasp_exec.executive.grasp_stages import grasp_stages
    from regrasp_exec.executive.planner import _MotionPlanner
    from regrasp_exec.grasps.hand_check import hand_path_hit
    from regrasp_exec.kinematics.ik import solve_pose
    from regrasp_exec.plan.parse import load_plan
    from regrasp_exec.timing.phases import OPEN_MARGIN_M

    from ..conftest import REPO

    st = grasp_stages(load_plan(REPO / "plans" / "cheezit_pivot3.yaml"), RunOptions(), {})
    planner = _MotionPlanner(st, RunOptions(workers=1), None)
    group = tuple(st.executed.groups[0])
    oMobj0 = planner.segs[group[0]].start_pose

    def open_w(c):
        return min(planner.grip.max_opening, float(c.width) + OPEN_MARGIN_M)

    # the first grasp whose open hand the pre-check passes at the grasp (not all do: some
    # put the last link into the table)
    cand = next(c for c in st.grasps[0] if hand_path_hit(
        planner.scene, (oMobj0 @ c.objMtcp)[None], open_w(c), oMobj0,
        st.plan.robot.clearance_margin, "approach", group) is None)
    sol = solve_pose(planner.robot, oMobj0 @ cand.objMtcp, planner.q_home)
    assert sol.ok
    width = float(cand.width)
    failure = MotionFailure("approach", "collision", group, None, "the dense check's")
    open_w = open_w(cand)
    assert planner._hand_at_grasp(failure, sol.q, open_w, oMobj0, group) is failure
    marked = planner._hand_at_grasp(failure, sol.q, width - 0.004, oMobj0, group)
    assert marked.same_on == "every way"
    assert (marked.phase, marked.cause, marked.detail) == ("approach", "collision",
                                                           "the dense check's")
