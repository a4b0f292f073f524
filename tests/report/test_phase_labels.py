"""The joint plots' phase names: none drawn over another, short phases included."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from regrasp_exec.report.plots import _phase_labels  # noqa: E402


def test_names_of_short_phases_do_not_overlap():
    # the example's phases: transit, approach, close (0.17 s), carry, open, retreat, ...
    cuts = [0, 1150, 1380, 1550, 2750, 2920, 3120, 3980, 4180, 4330, 6300]
    names = ["transit", "approach", "close", "carry", "open", "retreat"]
    pid = [0, 1, 2, 3, 4, 5, 0, 1, 2, 3]
    spans = [(p, s, e) for p, s, e in zip(pid, cuts[:-1], cuts[1:])]
    t = np.arange(cuts[-1]) * 1e-3
    fig = plt.figure(figsize=(8.0, 2.0))
    ax = fig.add_subplot(1, 1, 1)
    ax.set_xlim(t[0], t[-1])
    fig.subplots_adjust(left=0.08, right=0.98)
    _phase_labels(ax, t, spans, names, fig.get_figwidth() * 72.0 * 0.90)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    boxes = [a.get_window_extent(r) for a in ax.texts]
    assert len(boxes) == len(spans)
    for i in range(len(boxes)):
        for j in range(i + 1, len(boxes)):
            assert not boxes[i].overlaps(boxes[j]), (ax.texts[i].get_text(), ax.texts[j].get_text())
    # each name stays centred on its phase
    for a, (_, s, e) in zip(ax.texts, spans):
        assert abs(a.xy[0] - 0.5 * (t[s] + t[e - 1])) < 1e-9
    plt.close(fig)
