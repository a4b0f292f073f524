"""The report's PNG figures (matplotlib on an Agg canvas, no pyplot state).

* :func:`plot_segment_metric`: a segment's normalized metric on the grip faces, its
  grasping region outlined (``metric_seg<i>.png``);
* :func:`plot_group`: a grasp group's intersection and the chosen grasp (``group<g>.png``);
* :func:`plot_joints`: joint positions or velocities against their limits (``joints*.png``);
* :func:`plot_segmentation`: a raw scene's cut, from above and from the side
  (``segmentation.png``).

matplotlib is imported inside the functions: importing this module costs numpy only
(:class:`regrasp_exec.report.pool.PlotPool` imports matplotlib ahead of time).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .data import RunArtifacts

__all__ = ["AXES", "GROUP_COLORS", "REGION_COLOR", "plot_group", "plot_joints",
           "plot_segment_metric", "plot_segmentation"]

AXES = "xyz"
#: Colour of a segment's grasping region (the paper's figures: yellow).
REGION_COLOR = "#f2c500"
#: One colour per grasp group (the paper's figures: red, green, then more).
GROUP_COLORS = ("#d62728", "#2ca02c", "#1f77b4", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
                "#e377c2")

def _figure(width_in: float, height_in: float):
    """A matplotlib Figure on an Agg canvas (no pyplot, no global backend change)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    return fig


#: zlib level of the PNGs: 3 encodes the report's figures in 60 % of the default 6's time,
#: for files about 10 % larger (flat colours and lines compress well at any level)
PNG_COMPRESS_LEVEL = 3


def _save(fig, path: Path | None) -> Path | bytes:
    """Write the PNG to ``path``; with ``path=None`` return the PNG's bytes instead."""
    kw = {"format": "png", "metadata": {"Software": None},
          "pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}}
    if path is None:
        import io

        buf = io.BytesIO()
        fig.savefig(buf, **kw)
        return buf.getvalue()
    fig.savefig(path, **kw)
    return path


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


def _outline(ax, art: RunArtifacts, a: int, mask_grid: np.ndarray, color: str, lw: float = 2.0,
             label: str | None = None) -> None:
    """Draw the exact outline (cell edges) of the True cells of ``mask_grid`` (rows=c, cols=b)."""
    from matplotlib.collections import LineCollection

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
    if segs:
        # a dark halo under the coloured line keeps the outline visible on any cell colour
        ax.add_collection(LineCollection(segs, colors="black", linewidths=lw + 1.5))
        ax.add_collection(LineCollection(segs, colors=color, linewidths=lw, label=label))


def _background(ax, art: RunArtifacts, a: int, seg: int | None) -> None:
    """Unsupported cells white, supported-but-infeasible cells (segment ``seg``) dark grey."""
    from matplotlib.colors import ListedColormap

    cat = np.zeros(len(art.axis))
    cat[np.asarray(art.supported, dtype=bool)] = 1.0
    if seg is not None:
        infeasible = np.asarray(art.supported, dtype=bool) & ~np.isfinite(art.eta[seg])
        cat[infeasible] = 2.0
    grid, _ = _face_grid(art, a, cat, fill=0.0)
    cmap = ListedColormap(["#ffffff", "#d9d9d9", "#4d4d4d"])
    ext = _face_extent_cm(art, a)
    ax.imshow(grid, origin="lower", extent=ext, cmap=cmap, vmin=-0.5, vmax=2.5,
              interpolation="nearest", aspect="equal")
    _hatch(ax, art, a, grid == 0.0)


def _hatch(ax, art: RunArtifacts, a: int, mask_grid: np.ndarray) -> None:
    """Hatch the cells of ``mask_grid`` (unsupported cells), so that they read as 'no data'."""
    from matplotlib.patches import Rectangle

    x0, _, y0, _ = _face_extent_cm(art, a)
    db, dc = (100.0 * s for s in art.cell_size(a))
    for r, c in zip(*np.nonzero(mask_grid), strict=True):
        ax.add_patch(Rectangle((x0 + c * db, y0 + r * dc), db, dc, fill=False, hatch="///",
                               edgecolor="0.6", linewidth=0.0))


def _metric_cmap():
    """Light to dark blue (no yellow, so that the yellow region outline stands out)."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    return ListedColormap(colormaps["Blues"](np.linspace(0.2, 1.0, 256)), name="metric")


def _closing_axes(art: RunArtifacts) -> list[int]:
    return sorted(int(a) for a in art.grid_shape if np.any(np.asarray(art.axis) == a))


def plot_segment_metric(art: RunArtifacts, seg: int, path: str | Path) -> Path:
    """Heat map of the normalized metric of segment ``seg`` on each grip-face pair.

    One panel per closing axis: eta_n on the cell grid (axes in cm along the face's
    body axes, colour bar), the grasping region outlined in the region colour;
    unsupported cells white, supported but infeasible cells dark grey.

    Args:
        art: The run.
        seg: Segment index (0-based).
        path: PNG file to write.

    Returns:
        The path written.
    """
    from matplotlib.patches import Patch

    path = None if path is None else Path(path)
    axes_list = _closing_axes(art)
    n = max(1, len(axes_list))
    fig = _figure(max(8.5, 5.2 * n + 0.6), 6.4)
    kind = art.segment_kinds[seg]
    region = np.asarray(art.regions[seg], dtype=bool)
    fig.suptitle(f"{art.plan_name}: segment {seg} ({kind}), normalized grasp metric "
                 f"\u03b7\u2099 on the grip faces\ngrasping region: {int(region.sum())} of "
                 f"{int(np.sum(art.supported))} supported candidates", fontsize=11)
    if not axes_list:
        ax = fig.add_subplot(1, 1, 1)
        ax.text(0.5, 0.5, "no grip-face pair fits the gripper", ha="center", va="center")
        ax.set_axis_off()
        return _save(fig, path)
    im = None
    for k, a in enumerate(axes_list):
        ax = fig.add_subplot(1, n, k + 1)
        b, c = art.face_axes(a)
        _background(ax, art, a, seg)
        grid, _ = _face_grid(art, a, art.eta_n[seg])
        im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", extent=_face_extent_cm(art, a),
                       cmap=_metric_cmap(), vmin=0.0, vmax=1.0, interpolation="nearest", aspect="equal")
        rgrid, _ = _face_grid(art, a, region, fill=False)
        _outline(ax, art, a, rgrid, REGION_COLOR, lw=2.5)
        ax.set_xlabel(f"body {AXES[b]} (cm)")
        ax.set_ylabel(f"body {AXES[c]} (cm)")
        ax.set_title(f"grip faces \u00b1{AXES[a]} (closing along {AXES[a]}, "
                     f"width {100 * float(art.extents[a]):.1f} cm)", fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.85, label="normalized metric \u03b7\u2099 (1)")
    fig.legend(handles=[Patch(facecolor="none", edgecolor=REGION_COLOR, linewidth=2.5,
                              label="grasping region"),
                        Patch(facecolor="#ffffff", edgecolor="0.6", hatch="///",
                              label="unsupported (no cloud points)"),
                        Patch(facecolor="#4d4d4d", label="infeasible (\u03b7 = -inf)")],
               loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.95, bottom=0.14, top=0.85, wspace=0.3)
    return _save(fig, path)


def plot_group(art: RunArtifacts, group: int, path: str | Path, gammas=None) -> Path:
    """The intersection of grasp group ``group``'s regions on each grip-face pair.

    Cells in the intersection in the group's colour, cells in some member region
    only in light yellow, other supported cells grey; the chosen grasp (from the
    TCP pose) marked with a black cross.

    Args:
        art: The run.
        group: Group index (0-based).
        path: PNG file to write.
        gammas: gamma_i of the members (defaults to |intersection| / |region_i|).

    Returns:
        The path written.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    path = Path(path)
    members = tuple(art.groups[group])
    inter = np.asarray(art.intersections[group], dtype=bool)
    union = np.any(np.asarray(art.regions, dtype=bool)[list(members)], axis=0) if members else inter
    if gammas is None:
        gammas = [float(inter.sum()) / max(1, int(np.sum(art.regions[i]))) for i in members]
    color = GROUP_COLORS[group % len(GROUP_COLORS)]
    axes_list = _closing_axes(art)
    n = max(1, len(axes_list))
    fig = _figure(max(8.5, 5.2 * n + 0.6), 6.4)
    gtxt = ", ".join(f"{float(g):.3f}" if g is not None else "n/a" for g in gammas)
    fig.suptitle(f"{art.plan_name}: grasp {group} for segments {list(members)}\n"
                 f"intersection of their regions: {int(inter.sum())} cells, "
                 f"\u03b3\u1d62 = [{gtxt}]", fontsize=11)
    gc = art.grasp_cell(group)
    cat = np.where(inter, 3.0, np.where(union, 2.0, np.where(art.supported, 1.0, 0.0)))
    cmap = ListedColormap(["#ffffff", "#d9d9d9", "#f7e59a", color])
    for k, a in enumerate(axes_list):
        ax = fig.add_subplot(1, n, k + 1)
        b, c = art.face_axes(a)
        grid, _ = _face_grid(art, a, cat, fill=0.0)
        ax.imshow(grid, origin="lower", extent=_face_extent_cm(art, a), cmap=cmap, vmin=-0.5,
                  vmax=3.5, interpolation="nearest", aspect="equal")
        _hatch(ax, art, a, grid == 0.0)
        igrid, _ = _face_grid(art, a, inter, fill=False)
        _outline(ax, art, a, igrid, color, lw=1.0)
        if gc is not None and gc[0] == a:
            ax.plot([100 * gc[1][0]], [100 * gc[1][1]], marker="x", color="black", markersize=14,
                    markeredgewidth=3)
        ax.set_xlabel(f"body {AXES[b]} (cm)")
        ax.set_ylabel(f"body {AXES[c]} (cm)")
        ax.set_title(f"grip faces \u00b1{AXES[a]} (closing along {AXES[a]})", fontsize=10)
    if not axes_list:
        ax = fig.add_subplot(1, 1, 1)
        ax.text(0.5, 0.5, "no grip-face pair fits the gripper", ha="center", va="center")
        ax.set_axis_off()
    fig.legend(handles=[Patch(facecolor=color, label="intersection (grasp region)"),
                        Patch(facecolor="#f7e59a", label="in a member region only"),
                        Patch(facecolor="#d9d9d9", label="supported"),
                        Patch(facecolor="#ffffff", edgecolor="0.6", hatch="///", label="unsupported"),
                        Line2D([], [], marker="x", color="black", linestyle="none",
                               markeredgewidth=3,
                               label="chosen grasp" if art.grasps_executed else
                               "best-ranked grasp (the motion executed other groups)")],
               loc="lower center", ncol=3 if n == 1 else 5, fontsize=9, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.95, bottom=0.17 if n == 1 else 0.14, top=0.85,
                        wspace=0.3)
    return _save(fig, path)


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


def _phase_labels(ax, t, spans, pnames, width_pt: float, fontsize: float = 6.0) -> None:
    """The phase names along the top of ``ax``, each centred on its phase; a name that
    would overlap the one before it (short phases: approach, close, open, retreat) goes
    one line lower (up to three lines), so none is drawn over another."""
    span = max(float(t[-1] - t[0]), 1e-9)
    ends: list[float] = []  # right end (pt) of the last name on each line
    for pid, s, e in spans:
        label = pnames[pid] if 0 <= pid < len(pnames) else str(pid)
        centre = 0.5 * (t[s] + t[e - 1])
        x = (centre - t[0]) / span * width_pt
        half = 0.3 * fontsize * len(label) + 1.0  # about half the name's width (pt)
        line = next((i for i, end in enumerate(ends) if x - half > end), len(ends))
        if line >= 3:
            line = int(np.argmin(ends))
        if line == len(ends):
            ends.append(x + half)
        else:
            ends[line] = x + half
        ax.annotate(label, (centre, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(0, -1.5 - (fontsize + 1.0) * line), textcoords="offset points",
                    ha="center", va="top", fontsize=fontsize, annotation_clip=False)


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
    from matplotlib.ticker import MaxNLocator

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
    fig = _figure(13.0 if len(columns) == 2 else 8.0, 1.55 * nj + 1.2)
    fig.suptitle(f"{art.plan_name}: joint {what} against their limits "
                 f"(dashed), duration {t[-1] - t[0]:.2f} s", fontsize=11)
    spans = _phase_spans(traj["phase"])
    pnames = list(traj.get("phase_names", []))
    for j in range(nj):
        curves = ((q_plot[:, j], q_min[j], q_max[j], "rad"),
                  (qd_plot[:, j], -v_max[j], v_max[j], "rad/s"))
        for k, col in enumerate(columns):
            y, lo, hi, unit = curves[col]
            ax = fig.add_subplot(nj, len(columns), len(columns) * j + k + 1)
            ax.plot(t_plot, y, color="#1f77b4", linewidth=1.2)
            pad = 0.08 * (hi - lo)
            # one collection each for the limits and the phase boundaries (cheap to draw)
            ax.hlines([lo, hi], t[0], t[-1], colors="#d62728", linestyles="--", linewidth=1.0)
            if len(spans) > 1:
                ax.vlines([t[s] for _, s, _e in spans[1:]], lo - pad, hi + pad, colors="0.6",
                          linewidth=0.6)
            ax.set_ylim(lo - pad, hi + pad)
            ax.set_xlim(t[0], t[-1])
            ax.set_ylabel(f"{names[j]}\n({unit})", fontsize=8)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.set_title("position q" if col == 0 else "velocity dq/dt", fontsize=10)
                _phase_labels(ax, t, spans, pnames, fig.get_figwidth() * 72.0 * 0.90
                              / len(columns))
            # few ticks: Tick objects dominate the drawing time of 14 small panels
            ax.yaxis.set_major_locator(MaxNLocator(3))
            if j == nj - 1:
                ax.set_xlabel("time (s)")
                ax.xaxis.set_major_locator(MaxNLocator(8))
            else:
                ax.set_xticks([])
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.05, top=0.93, hspace=0.25, wspace=0.18)
    return _save(fig, path)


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
    from matplotlib.patches import Polygon, Rectangle

    pts = art.points_body @ art.object_poses[0][:3, :3].T + art.object_poses[0][:3, 3]
    box = np.array([[sx, sy] for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]) * art.extents[:2] / 2
    box = box @ art.object_poses[0][:2, :2].T + art.object_poses[0][:2, 3]
    cl, table = seg.get("clusters") or {}, seg.get("table") or {}
    fig = _figure(11.0, 5.6)
    fig.suptitle(f"{art.plan_name}: the object cut out of the scene\n{seg.get('points_in')} points "
                 f"in, {seg.get('non_finite')} without depth, table {table.get('inliers')} inliers, "
                 f"{cl.get('count')} clusters, object = cluster {cl.get('chosen')} "
                 f"({cl.get('chosen_by')}), {seg.get('points_kept')} points kept", fontsize=11)
    top, side = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    if len(table.get("footprint") or []) >= 3:
        top.add_patch(Polygon(table["footprint"], closed=True, facecolor="#efe6d8",
                              edgecolor="#b59b7a", label="table inliers"))
    th = float(table.get("height") or art.table_height)
    side.axhline(th, color="#b59b7a", lw=2, label="table plane")
    label = "other clusters"
    for i, c in enumerate(cl.get("list") or []):
        foot = np.asarray(c["footprint"])
        if i == cl.get("chosen") or len(foot) < 3:
            continue
        top.add_patch(Polygon(foot, closed=True, facecolor="#bbbbbb", edgecolor="#666666",
                              label=label))
        label = None
        top.text(*foot.mean(axis=0), f"{i}: {c['points']}", ha="center", va="center", fontsize=8)
        side.add_patch(Rectangle((foot[:, 0].min(), c["z"][0]), np.ptp(foot[:, 0]),
                                 c["z"][1] - c["z"][0], facecolor="#bbbbbb", edgecolor="#666666"))
    crop = seg.get("crop")
    if crop:
        lo, hi = crop["min"], crop["max"]
        top.add_patch(Rectangle(lo[:2], hi[0] - lo[0], hi[1] - lo[1], fill=False, ls="--",
                                edgecolor="0.3", label="crop box"))
    top.scatter(pts[:, 0], pts[:, 1], s=1, color="#d62728", label="object points kept")
    top.add_patch(Polygon(box, closed=True, fill=False, edgecolor="black", lw=1.2,
                          label="fitted box"))
    side.scatter(pts[:, 0], pts[:, 2], s=1, color="#d62728")
    for ax, ylab, title in ((top, "world y (m)", "from above"), (side, "world z (m)", "from the side")):
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("world x (m)")
        ax.set_ylabel(ylab)
        ax.set_title(title, fontsize=10)
    top.legend(loc="best", fontsize=8, markerscale=6)
    fig.subplots_adjust(left=0.07, right=0.97, bottom=0.1, top=0.84, wspace=0.25)
    return _save(fig, Path(path))
