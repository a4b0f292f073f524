"""The joint plots' phase names: none drawn over another, short phases included."""

from __future__ import annotations

import numpy as np

from regrasp_exec.report.plots import _phase_labels
from regrasp_exec.report.raster import Axes, Canvas


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def test_names_of_short_phases_do_not_overlap():
    # the example's phases: transit, approach, close (0.17 s), carry, open, retreat, ...
    cuts = [0, 1150, 1380, 1550, 2750, 2920, 3120, 3980, 4180, 4330, 6300]
    names = ["transit", "approach", "close", "carry", "open", "retreat"]
    pid = [0, 1, 2, 3, 4, 5, 0, 1, 2, 3]
    spans = [(p, s, e) for p, s, e in zip(pid, cuts[:-1], cuts[1:])]
    t = np.arange(cuts[-1]) * 1e-3
    canvas = Canvas(800, 200)
    ax = Axes(canvas, (64, 40, 784, 180), (t[0], t[-1]), (0.0, 1.0))
    boxes = _phase_labels(canvas, ax, t, spans, names)
    assert len(boxes) == len(spans)
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not _overlap(boxes[i], boxes[j]), (names[pid[i]], names[pid[j]])
    # each name stays centred on its phase, below the top of the axes
    for box, (_, s, e) in zip(boxes, spans):
        centre = float(ax.px(0.5 * (t[s] + t[e - 1]), 0.0)[0])
        assert abs(0.5 * (box[0] + box[2]) - centre) <= 1.0
        assert box[1] >= ax.box[1]
    # the same names in one line would overlap (the test can fail)
    one_line = [(b[0], ax.box[1], b[2], ax.box[1] + b[3] - b[1]) for b in boxes]
    assert any(_overlap(one_line[i], one_line[i + 1]) for i in range(len(one_line) - 1))
