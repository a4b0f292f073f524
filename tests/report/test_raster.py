"""report.raster: the Pillow canvas the report's figures are drawn on, and what it promises
(ticks, text placement, the image's orientation, dashes, legends inside the figure)."""

from __future__ import annotations

import io
import subprocess
import sys

import numpy as np
from PIL import Image

from regrasp_exec.report.plots import metric_colors
from regrasp_exec.report.raster import Axes, Canvas, legend, nice_ticks, tick_labels


def _pixels(canvas: Canvas) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(canvas.png())).convert("RGB")).astype(int)


def test_nice_ticks():
    assert np.allclose(nice_ticks(-8.0, 8.0, most=8), np.arange(-7.5, 7.6, 2.5))
    assert np.allclose(nice_ticks(0.0, 6.3, most=9), np.arange(0, 7))
    assert np.allclose(nice_ticks(-3.2, 3.2, most=4), [-2.0, 0.0, 2.0])
    assert np.allclose(nice_ticks(0.0, 1.0, most=6), np.linspace(0, 1, 6))
    for lo, hi, most in ((-0.61, 0.45, 7), (0.46, 0.76, 6), (-2.9, 3.7, 4), (1e-3, 2e-3, 5)):
        t = nice_ticks(lo, hi, most)
        assert 2 <= len(t) <= most and t[0] >= lo - 1e-12 and t[-1] <= hi + 1e-12
        steps = np.diff(t)
        assert np.allclose(steps, steps[0])
        mantissa = steps[0] / 10 ** np.floor(np.log10(steps[0]))
        assert any(abs(mantissa - m) < 1e-9 for m in (1, 2, 2.5, 5))


def test_tick_labels():
    assert tick_labels(np.array([-2.5, 0.0, 2.5])) == ["\u22122.5", "0.0", "2.5"]
    assert tick_labels(np.array([0.0, 2.0, 4.0])) == ["0", "2", "4"]
    assert tick_labels(np.array([0.0, 0.05, 0.1])) == ["0.00", "0.05", "0.10"]


def test_text_lies_in_its_box_aligned_as_asked():
    c = Canvas(300, 200)
    box = c.text(200.0, 100.0, "joint 1 (rad)", 10.0, ha="right", va="center")
    assert abs(box[2] - 200.0) <= 0.5 and abs(0.5 * (box[1] + box[3]) - 100.0) <= 0.5
    up = c.text(50.0, 100.0, "metric", 10.0, ha="center", va="center", rotation=90)
    assert up[3] - up[1] > up[2] - up[0]  # reads upwards: taller than wide
    ink = _pixels(c).sum(axis=2) < 600
    ys, xs = np.nonzero(ink)
    assert ink.sum() > 50
    inside = np.zeros_like(ink)
    for x0, y0, x1, y1 in (box, up):
        inside[int(y0) - 1:int(np.ceil(y1)) + 1, int(x0) - 1:int(np.ceil(x1)) + 1] = True
    assert not (ink & ~inside).any()


def test_image_rows_go_up_and_cells_land_under_their_data():
    c = Canvas(200, 200)
    ax = Axes(c, (20, 20, 180, 180), (0.0, 2.0), (0.0, 2.0))
    red, blue = np.array([214, 39, 40]), np.array([31, 119, 180])
    grid = np.zeros((2, 2, 3), np.uint8)
    grid[0, 0] = red  # row 0 is the bottom row (y from 0 to 1), column 0 the left one
    grid[1, 1] = blue
    ax.image(grid, (0.0, 2.0, 0.0, 2.0))
    img = _pixels(c)
    for (x, y), color in (((0.5, 0.5), red), ((1.5, 1.5), blue)):
        u, v = ax.px(x, y)
        assert np.abs(img[int(v), int(u)] - color).max() <= 2
    u, v = ax.px(0.5, 1.5)  # top left: black
    assert img[int(v), int(u)].max() <= 2


def test_equal_axes_keep_one_scale():
    c = Canvas(400, 200)
    ax = Axes(c, (0, 0, 400, 200), (-8.0, 8.0), (-2.0, 2.0), equal=True)
    left, top, right, bottom = ax.box
    assert abs((right - left) / 16.0 - (bottom - top) / 4.0) < 1e-9
    assert abs(0.5 * (left + right) - 200.0) < 1e-9 and right - left <= 400.0


def test_dashes_leave_gaps():
    solid, dashed = Canvas(300, 40), Canvas(300, 40)
    for c, dash in ((solid, None), (dashed, (6.0, 3.0))):
        c.line([(10.0, 20.0), (290.0, 20.0)], "#d62728", 1.5, dash)
    row_s = _pixels(solid)[20, 10:290].sum(axis=1) < 600
    row_d = _pixels(dashed)[20, 10:290].sum(axis=1) < 600
    assert row_s.all()
    assert 0.5 < row_d.mean() < 0.8  # 6 on, 3 off


def test_legend_stays_inside_the_figure():
    c = Canvas(500, 200)
    entries = [({"face": "#d62728"}, "intersection (grasp region)"),
               ({"face": "#f7e59a"}, "in a member region only"),
               ({"marker": "x"}, "best-ranked grasp (the motion executed other groups)")]
    bottom = legend(c, entries, 250.0, 190.0, ncol=3, valign="bottom")
    assert abs(bottom - 190.0) < 1e-9
    ink = _pixels(c).sum(axis=2) < 600
    xs = np.nonzero(ink.any(axis=0))[0]
    ys = np.nonzero(ink.any(axis=1))[0]
    assert xs.min() >= 5 and xs.max() <= 495 and ys.max() <= 191
    assert ys.max() - ys.min() > 25  # three entries do not fit one row of 500 pixels


def test_metric_colours_darken_with_the_metric():
    v = np.linspace(0.0, 1.0, 11)
    lum = metric_colors(v).astype(int).sum(axis=1)
    assert (np.diff(lum) < 0).all()
    assert tuple(metric_colors(1.0)) == (8, 48, 107)  # ColorBrewer Blues' darkest
    assert tuple(metric_colors(2.0)) == (8, 48, 107) and tuple(metric_colors(-1.0)) == tuple(
        metric_colors(0.0))


def test_a_report_is_drawn_without_matplotlib(repo, tmp_path):
    code = ("import sys\n"
            "from regrasp_exec.executive import RunOptions, run_plan, write_outputs\n"
            f"r = run_plan({str(repo / 'plans' / 'cheezit_pivot3.yaml')!r}, RunOptions(motion=False))\n"
            f"files = write_outputs(r, {str(tmp_path)!r})\n"
            "assert any(str(p).endswith('.png') for p in files.values())\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=repo)
    assert out.stdout.strip() == "[]", out.stdout
    assert len(list(tmp_path.glob("*.png"))) >= 4
