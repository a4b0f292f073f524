"""The group loop (executive/groups.py) on stand-ins: where a group in the air is put down."""

from __future__ import annotations

from types import SimpleNamespace

from regrasp_exec.executive.groups import _GroupLoop


class _Down(_GroupLoop):
    """``_put_down_inside`` with the put-down itself replaced: it can put the object down
    after the segments in ``can``; segments 0..3 are the plan's."""

    def __init__(self, can):
        self.stages = SimpleNamespace(segments=range(4))
        self.put_down_after, self.can, self.asked = set(), can, []

    def _insert_put_down(self, after, why):
        self.asked.append(after)
        self.put_down_after.add(after)
        return (10 + 2 * after, 11 + 2 * after) if after in self.can else None


def test_a_group_in_the_air_is_put_down_at_its_first_boundary_that_can_be():
    air = {1: "in the air", 2: "in the air", 4: "in the air"}.get  # after which segment
    loop = _Down(can={2})
    assert loop._put_down_inside((1, 2, 3), air) == (1, (14, 15))  # after segment 2
    assert loop.asked == [1, 2]
    # once per boundary: the same group again finds none left
    assert loop._put_down_inside((1, 2, 3), air) is None and loop.asked == [1, 2]


def test_no_put_down_after_an_inserted_segment_or_where_the_object_rests():
    air = {4: "in the air"}.get
    loop = _Down(can={0, 1, 2, 3, 4})
    assert loop._put_down_inside((0, 4, 3), air) is None  # 4 is an inserted lift
    assert loop.asked == []
