"""The report's PNG figures, drawn with :mod:`regrasp_exec.report.raster` (Pillow).

* :func:`plot_segment_metric`: a segment's normalized metric on the grip faces, its
  grasping region outlined (``metric_seg<i>.png``);
* :func:`plot_group`: a grasp group's intersection and the chosen grasp (``group<g>.png``);
* :func:`plot_joints`: joint positions or velocities against their limits (``joints*.png``);
* :func:`plot_segmentation`: a raw scene's cut, from above and from the side
  (``segmentation.png``).

Each figure takes a few milliseconds (matplotlib took about half a second a figure, and a
second to import): the report is drawn in the run's own process after the plan.
Sizes are pixels, line widths and text sizes points (100 pixels an inch), as the
matplotlib figures these replace.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .data import RunArtifacts
from .raster import DPI, Axes, Canvas, legend, nice_ticks, tick_labels

__all__ = ["AXES", "GROUP_COLORS", "REGION_COLOR", "metric_colors", "plot_group", "plot_joints",
           "plot_segment_metric", "plot_segmentation", "same_metric_figure"]

AXES = "xyz"
#: Colour of a segment's grasping region (the paper's figures: yellow).
REGION_COLOR = "#f2c500"
#: One colour per grasp group (the paper's figures: red, green, then more).
GROUP_COLORS = ("#d62728", "#2ca02c", "#1f77b4", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
                "#e377c2")
#: Cell colours: unsupported (hatched), supported, supported but infeasible.
UNSUPPORTED, SUPPORTED, INFEASIBLE = "#ffffff", "#d9d9d9", "#4d4d4d"
#: Cells in a member region of a group only (not in the intersection).
MEMBER_ONLY = "#f7e59a"
#: ColorBrewer's nine-class sequential "Blues", light to dark.
_BLUES = ("#f7fbff", "#deebf7", "#c6dbef", "#9ecae1", "#6baed6", "#4292c6", "#2171b5",
          "#08519c", "#08306b")
#: The metric's colours run over this part of the blues (no near-white: white is "no data").
_BLUES_FROM = 0.2
#: Points to pixels.
PT = DPI / 72.0


def metric_colors(values) -> np.ndarray:
    """(..., 3) uint8 colours of normalized metric values in [0, 1] (light to dark blue, no
    yellow, so that the yellow region outline stands out); values outside are clipped."""
    anchors = np.array([[int(c[i:i + 2], 16) for i in (1, 3, 5)] for c in _BLUES], dtype=float)
    v = _BLUES_FROM + (1.0 - _BLUES_FROM) * np.clip(np.asarray(values, dtype=float), 0.0, 1.0)
    pos = v * (len(anchors) - 1)
    i = np.minimum(pos.astype(int), len(anchors) - 2)
    f = (pos - i)[..., None]
    return np.round(anchors[i] * (1.0 - f) + anchors[i + 1] * f).astype(np.uint8)


def _hex(color: str) -> np.ndarray:
    return np.array([int(color[i:i + 2], 16) for i in (1, 3, 5)], dtype=np.uint8)


def _face_grid(art: RunArtifacts, a: int, values: np.ndarray, fill=np.nan) -> tuple[np.ndarray, np.ndarray]:
    """Scatter per-candidate ``values`` (N,) of closing axis ``a`` onto the (rows=c, cols=b) cell grid.

    Returns the grid and the (N,) mask of candidates with that closing axis.
    """
    nb, nc = art.grid_shape[a]
    values = np.asarray(values)
    dtype = float if isinstance(fill, float) and math.isnan(fill) else values.dtype
    grid = np.full((nc, nb), fill, dtype=dtype)
    sel = np.asarray(art.axis) == a
    cells = np.asarray(art.cell)[sel]
    grid[cells[:, 1], cells[:, 0]] = values[sel]
    return grid, sel


def _face_extent_cm(art: RunArtifacts, a: int) -> list[float]:
    b, c = art.face_axes(a)
    eb, ec = 100.0 * float(art.extents[b]), 100.0 * float(art.extents[c])
    return [-eb / 2, eb / 2, -ec / 2, ec / 2]


def _outline_segments(art: RunArtifacts, a: int, mask_grid: np.ndarray) -> list:
    """The exact outline (cell edges, data units) of the True cells of ``mask_grid``
    (rows=c, cols=b)."""
    x0, _, y0, _ = _face_extent_cm(art, a)
    db, dc = (100.0 * s for s in art.cell_size(a))
    m = np.pad(np.asarray(mask_grid, dtype=bool), 1)
    segs = []
    rows, cols = np.nonzero(m[1:-1, 1:-1])
    for r, c in zip(rows + 1, cols + 1, strict=True):
        xl, xr = x0 + (c - 1) * db, x0 + c * db
        yb, yt = y0 + (r - 1) * dc, y0 + r * dc
        if not m[r, c - 1]:
            segs.append([(xl, yb), (xl, yt)])
        if not m[r, c + 1]:
            segs.append([(xr, yb), (xr, yt)])
        if not m[r - 1, c]:
            segs.append([(xl, yb), (xr, yb)])
        if not m[r + 1, c]:
            segs.append([(xl, yt), (xr, yt)])
    return segs


def _outline(ax: Axes, art: RunArtifacts, a: int, mask_grid: np.ndarray, color: str,
             lw: float = 2.0) -> None:
    """Outline the True cells of ``mask_grid``; a dark halo under the coloured line keeps
    it visible on any cell colour."""
    segs = _outline_segments(art, a, mask_grid)
    ax.segments(segs, "black", (lw + 1.5) * PT)
    ax.segments(segs, color, lw * PT)


def _categories(art: RunArtifacts, seg: int | None) -> np.ndarray:
    """(N,) 0 unsupported, 1 supported, 2 supported but infeasible in segment ``seg``."""
    cat = np.zeros(len(art.axis))
    sup = np.asarray(art.supported, dtype=bool)
    cat[sup] = 1.0
    if seg is not None:
        cat[sup & ~np.isfinite(art.eta[seg])] = 2.0
    return cat


def _closing_axes(art: RunArtifacts) -> list[int]:
    return sorted(int(a) for a in art.grid_shape if np.any(np.asarray(art.axis) == a))


def _face_axes(canvas: Canvas, art: RunArtifacts, a: int, slot: tuple[float, float, float, float]
               ) -> Axes:
    """The axes of grip-face pair ``a`` (cm, equal scales) in the pixel box ``slot``."""
    ext = _face_extent_cm(art, a)
    return Axes(canvas, slot, ext[:2], ext[2:], equal=True)


def _face_decor(ax: Axes, art: RunArtifacts, a: int, title: str) -> None:
    b, c = art.face_axes(a)
    left, top, right, bottom = ax.box
    ax.frame()
    ax.xticks(nice_ticks(*ax.xlim, most=max(3, int((right - left) / 45) + 1)))
    ax.yticks(nice_ticks(*ax.ylim, most=max(3, int((bottom - top) / 45) + 1)))
    ax.xlabel(f"body {AXES[b]} (cm)")
    ax.ylabel(f"body {AXES[c]} (cm)")
    ax.title(title)


def _slots(width: float, height: float, n: int, colorbar: bool, bottom: float = 0.14
           ) -> list[tuple]:
    """Pixel boxes of ``n`` side-by-side panels (and their colour bars' gaps, or None);
    ``bottom``: the margin below them, a fraction of the height."""
    left, right, top, bottom = 0.08 * width, 0.95 * width, 0.15 * height, (1 - bottom) * height
    gap = 0.3 * (right - left) / (n + 0.3 * (n - 1))
    w = (right - left - gap * (n - 1)) / n
    out = []
    for k in range(n):
        x0 = left + k * (w + gap)
        if colorbar:  # the bar's place: beside the panel (:func:`_bar_box`)
            out.append(((x0, top, x0 + 0.80 * w, bottom), 0.05 * w))
        else:
            out.append(((x0, top, x0 + w, bottom), None))
    return out


def _bar_box(ax: Axes, slot: tuple, gap: float) -> tuple:
    """The colour bar's box: ``gap`` pixels right of the panel ``ax`` (whose box an equal
    aspect may have narrowed), 85 % of the slot's height."""
    h = slot[3] - slot[1]
    x0 = ax.box[2] + gap
    return (x0, slot[1] + 0.075 * h, x0 + min(25.0, gap), slot[3] - 0.075 * h)


def _colorbar(canvas: Canvas, box: tuple, label: str) -> None:
    """A vertical colour bar of :func:`metric_colors` from 0 (bottom) to 1 (top)."""
    x0, y0, x1, y1 = box
    ramp = metric_colors(np.linspace(1.0, 0.0, 256))[:, None, :]
    canvas.paste(ramp, box)
    canvas.rect(x0, y0, x1, y1, outline="black", width=0.8)
    ticks = np.linspace(0.0, 1.0, 6)
    for v, s in zip(ticks, tick_labels(ticks), strict=True):
        y = y1 - v * (y1 - y0)
        canvas.line([(x1, y), (x1 + 3.5, y)], "black", 0.8)
        canvas.text(x1 + 5.0, y, s, 10.0, ha="left", va="center")
    canvas.text(x1 + 5.0 + canvas.text_size("0.0", 10.0)[0] + 6.0, 0.5 * (y0 + y1), label, 10.0,
                ha="left", va="center", rotation=90)


def _no_faces(canvas: Canvas) -> None:
    canvas.text(0.5 * canvas.width, 0.5 * canvas.height, "no grip-face pair fits the gripper", 10.0)


def plot_segment_metric(art: RunArtifacts, seg: int, path: str | Path | None) -> Path | bytes:
    """Heat map of the normalized metric of segment ``seg`` on each grip-face pair.

    One panel per closing axis: eta_n on the cell grid (axes in cm along the face's
    body axes, colour bar), the grasping region outlined in the region colour;
    unsupported cells white (hatched), supported but infeasible cells dark grey.

    Args:
        art: The run.
        seg: Segment index (0-based).
        path: PNG file to write; None returns the PNG's bytes.

    Returns:
        The path written (or the bytes).
    """
    axes_list = _closing_axes(art)
    n = max(1, len(axes_list))
    canvas = Canvas(max(850.0, 520.0 * n + 60.0), 640.0)
    kind = art.segment_kinds[seg]
    region = np.asarray(art.regions[seg], dtype=bool)
    canvas.text(0.5 * canvas.width, 12.0,
                f"{art.plan_name}: segment {seg} ({kind}), normalized grasp metric "
                f"\u03b7\u2099 on the grip faces\ngrasping region: {int(region.sum())} of "
                f"{int(np.sum(art.supported))} supported candidates", 11.0, va="top")
    if not axes_list:
        _no_faces(canvas)
        return canvas.save(None if path is None else Path(path))
    cat = _categories(art, seg)
    palette = np.stack([_hex(UNSUPPORTED), _hex(SUPPORTED), _hex(INFEASIBLE)])
    for a, (slot, bar) in zip(axes_list, _slots(canvas.width, canvas.height, n, True),
                              strict=True):
        ax = _face_axes(canvas, art, a, slot)
        ext = _face_extent_cm(art, a)
        cgrid, _ = _face_grid(art, a, cat, fill=0.0)
        pixels = palette[cgrid.astype(int)]
        egrid, _ = _face_grid(art, a, art.eta_n[seg])
        finite = np.isfinite(egrid)
        pixels[finite] = metric_colors(egrid[finite])
        ax.image(pixels, ext)
        ax.hatch(cgrid == 0.0, ext)
        rgrid, _ = _face_grid(art, a, region, fill=False)
        _outline(ax, art, a, rgrid, REGION_COLOR, lw=2.5)
        _face_decor(ax, art, a, f"grip faces \u00b1{AXES[a]} (closing along {AXES[a]}, "
                                f"width {100 * float(art.extents[a]):.1f} cm)")
        _colorbar(canvas, _bar_box(ax, slot, bar), "normalized metric \u03b7\u2099 (1)")
    legend(canvas, [({"face": None, "edge": REGION_COLOR, "edge_width": 2.5 * PT},
                     "grasping region"),
                    ({"face": UNSUPPORTED, "edge": "0.6", "hatch": True},
                     "unsupported (no cloud points)"),
                    ({"face": INFEASIBLE}, "infeasible (\u03b7 = \u2212inf)")],
           0.5 * canvas.width, canvas.height - 8.0, ncol=3, valign="bottom")
    return canvas.save(None if path is None else Path(path))


def same_metric_figure(a: RunArtifacts, b: RunArtifacts, seg: int) -> bool:
    """Whether :func:`plot_segment_metric` draws the same figure of segment ``seg`` from
    ``a`` and ``b`` (every input it reads is equal)."""
    if (a.plan_name, tuple(a.segment_kinds), dict(a.grid_shape)) != (
            b.plan_name, tuple(b.segment_kinds), dict(b.grid_shape)) or seg >= b.n_segments:
        return False
    pairs = [(a.extents, b.extents), (a.axis, b.axis), (a.cell, b.cell),
             (a.supported, b.supported), (a.eta[seg], b.eta[seg]),
             (a.eta_n[seg], b.eta_n[seg]), (a.regions[seg], b.regions[seg])]
    return all(np.shape(x) == np.shape(y) and np.array_equal(x, y, equal_nan=True)
               for x, y in pairs)


def plot_group(art: RunArtifacts, group: int, path: str | Path | None, gammas=None) -> Path | bytes:
    """The intersection of grasp group ``group``'s regions on each grip-face pair.

    Cells in the intersection in the group's colour, cells in some member region
    only in light yellow, other supported cells grey; the chosen grasp (from the
    TCP pose) marked with a black cross.

    Args:
        art: The run.
        group: Group index (0-based).
        path: PNG file to write; None returns the PNG's bytes.
        gammas: gamma_i of the members (defaults to |intersection| / |region_i|).

    Returns:
        The path written (or the bytes).
    """
    members = tuple(art.groups[group])
    inter = np.asarray(art.intersections[group], dtype=bool)
    union = np.any(np.asarray(art.regions, dtype=bool)[list(members)], axis=0) if members else inter
    if gammas is None:
        gammas = [float(inter.sum()) / max(1, int(np.sum(art.regions[i]))) for i in members]
    color = GROUP_COLORS[group % len(GROUP_COLORS)]
    axes_list = _closing_axes(art)
    n = max(1, len(axes_list))
    canvas = Canvas(max(850.0, 520.0 * n + 60.0), 640.0)
    gtxt = ", ".join(f"{float(g):.3f}" if g is not None else "n/a" for g in gammas)
    canvas.text(0.5 * canvas.width, 12.0,
                f"{art.plan_name}: grasp {group} for segments {list(members)}\n"
                f"intersection of their regions: {int(inter.sum())} cells, "
                f"\u03b3\u1d62 = [{gtxt}]", 11.0, va="top")
    gc = art.grasp_cell(group)
    cat = np.where(inter, 3.0, np.where(union, 2.0, np.where(art.supported, 1.0, 0.0)))
    palette = np.stack([_hex(UNSUPPORTED), _hex(SUPPORTED), _hex(MEMBER_ONLY), _hex(color)])
    for a, (slot, _) in zip(axes_list, _slots(canvas.width, canvas.height, n, False,
                                                     0.17 if n == 1 else 0.14),
                            strict=True):
        ax = _face_axes(canvas, art, a, slot)
        ext = _face_extent_cm(art, a)
        grid, _ = _face_grid(art, a, cat, fill=0.0)
        ax.image(palette[grid.astype(int)], ext)
        ax.hatch(grid == 0.0, ext)
        igrid, _ = _face_grid(art, a, inter, fill=False)
        _outline(ax, art, a, igrid, color, lw=1.0)
        if gc is not None and gc[0] == a:
            u, v = ax.px(100 * gc[1][0], 100 * gc[1][1])
            r = 7.0 * PT  # marker size 14 pt
            canvas.line([(u - r, v - r), (u + r, v + r)], "black", 3.0 * PT)
            canvas.line([(u - r, v + r), (u + r, v - r)], "black", 3.0 * PT)
        _face_decor(ax, art, a, f"grip faces \u00b1{AXES[a]} (closing along {AXES[a]})")
    if not axes_list:
        _no_faces(canvas)
    legend(canvas, [({"face": color}, "intersection (grasp region)"),
                    ({"face": MEMBER_ONLY}, "in a member region only"),
                    ({"face": SUPPORTED}, "supported"),
                    ({"face": UNSUPPORTED, "edge": "0.6", "hatch": True}, "unsupported"),
                    ({"marker": "x"}, "chosen grasp" if art.grasps_executed else
                     "best-ranked grasp (the motion executed other groups)")],
           0.5 * canvas.width, canvas.height - 8.0, ncol=3 if n == 1 else 5,
           valign="bottom")
    return canvas.save(None if path is None else Path(path))


def _phase_spans(phase: np.ndarray) -> list[tuple[int, int, int]]:
    """(phase id, first index, last index + 1) of each run of equal phase ids."""
    phase = np.asarray(phase).astype(int)
    if phase.size == 0:
        return []
    cut = np.flatnonzero(np.diff(phase)) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [phase.size]])
    return [(int(phase[s]), int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


def _envelope(t: np.ndarray, y: np.ndarray, bins: int = 800, values: bool = False) -> np.ndarray:
    """Min/max envelope of samples in ``bins`` equal index bins (times, or the (2*bins, J) values)."""
    n = len(t)
    if n <= 2 * bins:
        return y if values else t
    edges = np.linspace(0, n, bins + 1).astype(int)
    if not values:
        mid = t[(edges[:-1] + edges[1:]) // 2]
        return np.repeat(mid, 2)
    lo = np.minimum.reduceat(y, edges[:-1], axis=0)
    hi = np.maximum.reduceat(y, edges[:-1], axis=0)
    out = np.empty((2 * bins,) + y.shape[1:])
    out[0::2], out[1::2] = lo, hi
    return out


def _phase_labels(canvas: Canvas, ax: Axes, t, spans, pnames, size: float = 6.0) -> list[tuple]:
    """The phase names along the top of ``ax``, each centred on its phase; a name that
    would overlap the one before it (short phases: approach, close, open, retreat) goes
    one line lower (up to three lines), so none is drawn over another. Returns the boxes
    drawn (pixels)."""
    top = ax.box[1]
    lh = canvas.text_size("Ag", size)[1]
    ends: list[float] = []  # right end (pixels) of the last name on each line
    boxes = []
    for pid, s, e in spans:
        label = pnames[pid] if 0 <= pid < len(pnames) else str(pid)
        x = float(ax.px(0.5 * (t[s] + t[e - 1]), 0.0)[0])
        half = 0.5 * canvas.text_size(label, size)[0] + 1.0
        line = next((i for i, end in enumerate(ends) if x - half > end), len(ends))
        if line >= 3:
            line = int(np.argmin(ends))
        if line == len(ends):
            ends.append(x + half)
        else:
            ends[line] = x + half
        boxes.append(canvas.text(x, top + 1.5 * PT + lh * line, label, size, ha="center",
                                 va="top"))
    return boxes


def plot_joints(art: RunArtifacts, path: str | Path, joint_names=None,
                quantity: str = "both") -> Path:
    """Joint positions and/or velocities over time against their limits.

    Velocities are finite differences of the sampled positions. Phase changes are
    drawn as vertical lines, with the phase names along the top.

    Args:
        art: The run (``art.trajectory`` must not be None).
        path: PNG file to write.
        joint_names: Optional names of the 7 joints.
        quantity: ``both`` (two columns), ``position`` or ``velocity``.

    Returns:
        The path written.
    """
    traj = art.trajectory
    if traj is None:
        raise ValueError("plot_joints needs a trajectory")
    path = Path(path)
    t = np.asarray(traj["t"], dtype=float)
    q = np.asarray(traj["q"], dtype=float)
    qd = np.gradient(q, t, axis=0) if t.size > 1 else np.zeros_like(q)
    # Drawn from a min/max envelope of at most ~2 x 800 points per curve: the same picture
    # as every 1 kHz sample (extremes kept), at a fraction of the drawing time.
    t_plot = _envelope(t, q)
    q_plot = _envelope(t, q, values=True)
    qd_plot = _envelope(t, qd, values=True)
    q_min, q_max = np.asarray(traj["q_min"]), np.asarray(traj["q_max"])
    v_max = np.asarray(traj["v_max"])
    names = list(joint_names or [f"joint {j + 1}" for j in range(q.shape[1])])
    nj = q.shape[1]
    columns = {"position": [0], "velocity": [1], "both": [0, 1]}.get(quantity)
    if columns is None:
        raise ValueError(f'quantity "{quantity}" not in [both, position, velocity]')
    what = {"position": "positions", "velocity": "velocities"}.get(quantity,
                                                                    "positions and velocities")
    W, H = (1300.0 if len(columns) == 2 else 800.0), 100.0 * (1.55 * nj + 1.2)
    canvas = Canvas(W, H)
    canvas.text(0.5 * W, 0.02 * H, f"{art.plan_name}: joint {what} against their limits "
                f"(dashed), duration {t[-1] - t[0]:.2f} s", 11.0, va="top")
    spans = _phase_spans(traj["phase"])
    pnames = list(traj.get("phase_names", []))
    left, right, top, bottom = 0.08 * W, 0.98 * W, 0.07 * H, 0.95 * H
    h = (bottom - top) / (nj + 0.25 * (nj - 1))
    w = (right - left) / (len(columns) + 0.18 * (len(columns) - 1))
    t_end = t[-1] if t[-1] > t[0] else t[0] + 1.0
    for j in range(nj):
        curves = ((q_plot[:, j], q_min[j], q_max[j], "rad"),
                  (qd_plot[:, j], -v_max[j], v_max[j], "rad/s"))
        for k, col in enumerate(columns):
            y, lo, hi, unit = curves[col]
            pad = 0.08 * (hi - lo)
            x0, y0 = left + k * 1.18 * w, top + j * 1.25 * h
            ax = Axes(canvas, (x0, y0, x0 + w, y0 + h), (t[0], t_end), (lo - pad, hi + pad))
            for _, s, _e in spans[1:]:
                ax.vline(t[s], "0.6", 0.6 * PT)
            ax.hline(lo, "#d62728", 1.0 * PT, dash=(3.7 * PT, 1.6 * PT))
            ax.hline(hi, "#d62728", 1.0 * PT, dash=(3.7 * PT, 1.6 * PT))
            ax.plot(t_plot, np.clip(y, lo - pad, hi + pad), "#1f77b4", 1.2 * PT)
            ax.frame()
            ax.yticks(nice_ticks(lo - pad, hi + pad, most=4), size=7.0)
            ax.ylabel(f"{names[j]}\n({unit})", 8.0)
            if j == 0:
                ax.title("position q" if col == 0 else "velocity dq/dt")
                _phase_labels(canvas, ax, t, spans, pnames)
            if j == nj - 1:
                ax.xticks(nice_ticks(t[0], t_end, most=9), size=7.0)
                ax.xlabel("time (s)")
    return canvas.save(path)


def _equal_limits(xs: np.ndarray, ys: np.ndarray, box: tuple) -> tuple[tuple, tuple]:
    """Limits holding every point of ``xs``, ``ys`` (5 % margins) with one scale on both axes
    of the pixel ``box``: the shorter side's range grows (matplotlib's ``datalim``)."""
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    x0, x1 = (float(xs.min()), float(xs.max())) if xs.size else (0.0, 1.0)
    y0, y1 = (float(ys.min()), float(ys.max())) if ys.size else (0.0, 1.0)
    dx, dy = max(x1 - x0, 1e-3), max(y1 - y0, 1e-3)
    x0, x1, y0, y1 = x0 - 0.05 * dx, x1 + 0.05 * dx, y0 - 0.05 * dy, y1 + 0.05 * dy
    bw, bh = box[2] - box[0], box[3] - box[1]
    sx, sy = bw / (x1 - x0), bh / (y1 - y0)
    if sx > sy:  # x has room: widen its range
        half = 0.5 * bw / sy
        cx = 0.5 * (x0 + x1)
        x0, x1 = cx - half, cx + half
    else:
        half = 0.5 * bh / sx
        cy = 0.5 * (y0 + y1)
        y0, y1 = cy - half, cy + half
    return (x0, x1), (y0, y1)


def plot_segmentation(art: RunArtifacts, seg: dict, path: str | Path) -> Path:
    """The raw scene's segmentation (``report.json`` ``object.segmentation``), seen from
    above and from the side: the object's kept points (red dots) and its fitted box
    against the table's footprint, the other clusters' footprints (grey, numbered as in
    the report) and the crop box.

    Args:
        art: The run (the kept points and the box at g1).
        seg: The ``object.segmentation`` dict of a raw scene (``table`` and ``clusters`` set).
        path: PNG file to write.
    """
    pts = art.points_body @ art.object_poses[0][:3, :3].T + art.object_poses[0][:3, 3]
    box = np.array([[sx, sy] for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]) * art.extents[:2] / 2
    box = box @ art.object_poses[0][:2, :2].T + art.object_poses[0][:2, 3]
    cl, table = seg.get("clusters") or {}, seg.get("table") or {}
    W, H = 1100.0, 560.0
    canvas = Canvas(W, H)
    canvas.text(0.5 * W, 12.0, f"{art.plan_name}: the object cut out of the scene\n"
                f"{seg.get('points_in')} points in, {seg.get('non_finite')} without depth, "
                f"table {table.get('inliers')} inliers, {cl.get('count')} clusters, object = "
                f"cluster {cl.get('chosen')} ({cl.get('chosen_by')}), {seg.get('points_kept')} "
                "points kept", 11.0, va="top")
    left, right, top, bottom = 0.07 * W, 0.97 * W, 0.16 * H, 0.90 * H
    w = (right - left) / 2.25
    boxes = [(left, top, left + w, bottom), (right - w, top, right, bottom)]
    foot_table = np.asarray(table.get("footprint") or np.zeros((0, 2)), dtype=float).reshape(-1, 2)
    th = float(table.get("height") or art.table_height)
    others = [(i, np.asarray(c["footprint"], dtype=float).reshape(-1, 2), c)
              for i, c in enumerate(cl.get("list") or [])
              if i != cl.get("chosen") and len(c["footprint"]) >= 3]
    crop = seg.get("crop")
    # from above
    xy = [pts[:, :2], box, foot_table] + [f for _, f, _ in others]
    if crop:
        xy.append(np.array([crop["min"][:2], crop["max"][:2]], dtype=float))
    allxy = np.vstack([a for a in xy if len(a)])
    ax = Axes(canvas, boxes[0], *_equal_limits(allxy[:, 0], allxy[:, 1], boxes[0]))
    entries = []
    if len(foot_table) >= 3:
        canvas.polygon(ax.pxy(foot_table), fill="#efe6d8", outline="#b59b7a")
        entries.append(({"face": "#efe6d8", "edge": "#b59b7a"}, "table inliers"))
    for i, foot, c in others:
        canvas.polygon(ax.pxy(foot), fill="#bbbbbb", outline="#666666")
        u, v = ax.px(*foot.mean(axis=0))
        canvas.text(float(u), float(v), f"{i}: {c['points']}", 8.0)
    if others:
        entries.append(({"face": "#bbbbbb", "edge": "#666666"}, "other clusters"))
    if crop:
        lo, hi = crop["min"], crop["max"]
        (u0, u1), (v0, v1) = ax.px([lo[0], hi[0]], [lo[1], hi[1]])
        canvas.rect(u0, v0, u1, v1, outline="0.3", dash=(3.7 * PT, 1.6 * PT))
        entries.append(({"edge": "0.3"}, "crop box"))
    canvas.dots(ax.pxy(pts[:, :2]), "#d62728", 1.4)
    entries.append(({"dot": "#d62728"}, "object points kept"))
    canvas.polygon(ax.pxy(box), outline="black", width=1.2 * PT)
    entries.append(({"edge": "black", "edge_width": 1.2 * PT}, "fitted box"))
    ax.frame()
    _data_ticks(ax)
    ax.xlabel("world x (m)")
    ax.ylabel("world y (m)")
    ax.title("from above")
    legend(canvas, entries, ax.box[0] + 8.0, ax.box[1] + 6.0, ncol=1, size=8.0, align="left",
           background=True)
    # from the side
    xz = [pts[:, [0, 2]], np.array([[pts[:, 0].min(), th]])]
    for _, foot, c in others:
        xz.append(np.array([[foot[:, 0].min(), c["z"][0]], [foot[:, 0].max(), c["z"][1]]]))
    allxz = np.vstack(xz)
    side = Axes(canvas, boxes[1], *_equal_limits(allxz[:, 0], allxz[:, 1], boxes[1]))
    side.hline(th, "#b59b7a", 2.0 * PT)
    for _, foot, c in others:
        (u0, u1), (v0, v1) = side.px([foot[:, 0].min(), foot[:, 0].max()], c["z"][:2])
        canvas.rect(u0, v0, u1, v1, fill="#bbbbbb", outline="#666666")
    canvas.dots(side.pxy(pts[:, [0, 2]]), "#d62728", 1.4)
    side.frame()
    _data_ticks(side)
    side.xlabel("world x (m)")
    side.ylabel("world z (m)")
    side.title("from the side")
    return canvas.save(Path(path))


def _data_ticks(ax: Axes) -> None:
    left, top, right, bottom = ax.box
    ax.xticks(nice_ticks(*ax.xlim, most=max(3, int((right - left) / 70) + 1)))
    ax.yticks(nice_ticks(*ax.ylim, most=max(3, int((bottom - top) / 45) + 1)))
