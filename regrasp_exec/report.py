"""Feasibility reports: ``report.json``, ``report.md``, ``report.html`` and PNG plots.

The executive assembles a plain ``report`` dict (keys of DESIGN.md section 7)
and a :class:`RunArtifacts` (the arrays the pictures need); :func:`write_reports`
turns them into files:

* ``report.json``: the dict as is, made strictly JSON-safe by :func:`json_safe`
  (numpy arrays and scalars become lists and numbers, tuples lists, paths strings,
  NaN becomes ``null``, +inf and -inf become the strings ``"inf"`` and ``"-inf"``,
  so that an infinite pitch (a translation) stays distinguishable from a missing value).
* ``report.md``: summary, per-segment table, per-phase table, timings and the
  figures, referenced by relative file name (the PNGs lie beside it).
* ``report.html``: the same content in one self-contained page; the PNGs are
  embedded as base64 ``data:`` URIs, so the file can be moved or mailed alone.
* PNGs (matplotlib, Agg canvas, no pyplot state): ``metric_seg<i>.png`` (the
  normalized metric on the grip faces with the grasping region outlined),
  ``group<g>.png`` (the intersection of each grasp group with the chosen grasp)
  and ``joints.png`` (joint positions and velocities against their limits).

Segment and group numbers are 0-based everywhere, as in ``report.json``.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

logger = logging.getLogger(__name__)

__all__ = ["GROUP_COLORS", "REGION_COLOR", "RunArtifacts", "json_safe", "plot_group",
           "plot_joints", "plot_segment_metric", "plot_segmentation", "write_reports"]

AXES = "xyz"
#: Colour of a segment's grasping region (the paper's figures: yellow).
REGION_COLOR = "#f2c500"
#: One colour per grasp group (the paper's figures: red, green, then more).
GROUP_COLORS = ("#d62728", "#2ca02c", "#1f77b4", "#9467bd", "#ff7f0e", "#17becf", "#8c564b",
                "#e377c2")


@dataclass(frozen=True, eq=False)
class RunArtifacts:
    """Everything the report plots and the 3D scene need, as plain arrays.

    Attributes:
        plan_name: Name of the plan.
        points_body: (P,3) object cloud in the object's body (box) frame (m).
        extents: (3,) box extents (m); the box is centred at the body origin.
        object_poses: (S+1,4,4) world poses g1..g_{S+1} of the body frame.
        table_height: Height of the table plane (m).
        segment_kinds: (S,) ``'pivot'``, ``'slide'``, ...
        contacts_body: (N,2,3) candidate contact pairs, body frame (m).
        axis: (N,) closing-axis index of each candidate (0, 1, 2).
        cell: (N,2) int in-face cell indices along the two other axes (increasing axis order).
        grid_shape: Closing axis -> (cells along the first in-face axis, along the second).
        supported: (N,) bool, the cloud supports the candidate.
        eta: (S,N) raw metric (nan unsupported, -inf infeasible).
        eta_n: (S,N) normalized metric (nan where not feasible or not supported).
        regions: (S,N) bool grasping regions.
        groups: The partition, 0-based segment indices per grasp.
        intersections: (G,N) bool, the intersection of each group's regions.
        grasp_poses: Per group: world TCP pose (4x4) at the group's start pose, or None.
        grasp_widths: Per group: finger opening at the grasp (m), or None.
        trajectory: None without motion; else a dict with ``t`` (T,) s, ``q`` (T,7) rad,
            ``gripper`` (T,) finger opening (m), ``phase`` (T,) int index into
            ``phase_names``, ``object_pose`` (T,4,4), ``phase_names`` list[str],
            ``q_min``/``q_max``/``v_max`` (7,).
        robot_spec: The :class:`regrasp_exec.plan.RobotSpec` (to load the Panda meshes), None
            without motion.
        oMbase: (4,4) robot base placement in the world, None without motion.
    """

    plan_name: str
    points_body: np.ndarray
    extents: np.ndarray
    object_poses: np.ndarray
    table_height: float
    segment_kinds: tuple[str, ...]
    contacts_body: np.ndarray
    axis: np.ndarray
    cell: np.ndarray
    grid_shape: dict[int, tuple[int, int]]
    supported: np.ndarray
    eta: np.ndarray
    eta_n: np.ndarray
    regions: np.ndarray
    groups: tuple[tuple[int, ...], ...]
    intersections: np.ndarray
    grasp_poses: tuple[np.ndarray | None, ...]
    grasp_widths: tuple[float | None, ...]
    trajectory: dict | None = None
    robot_spec: object | None = None
    oMbase: np.ndarray | None = None

    @property
    def n_segments(self) -> int:
        """Number of segments S."""
        return len(self.segment_kinds)

    def group_of(self, segment: int) -> int | None:
        """Index of the group holding ``segment``, or None."""
        for g, members in enumerate(self.groups):
            if segment in members:
                return g
        return None

    def face_axes(self, closing_axis: int) -> tuple[int, int]:
        """The two in-face axes (increasing order) of the grip faces closing along ``closing_axis``."""
        b, c = (a for a in range(3) if a != closing_axis)
        return b, c

    def cell_size(self, closing_axis: int) -> tuple[float, float]:
        """Cell sizes (m) along the two in-face axes of the grip faces of ``closing_axis``."""
        b, c = self.face_axes(closing_axis)
        nb, nc = self.grid_shape[closing_axis]
        return float(self.extents[b]) / nb, float(self.extents[c]) / nc

    def grasp_cell(self, group: int) -> tuple[int, tuple[float, float]] | None:
        """Closing axis and in-face body coordinates (m) of the chosen grasp of ``group``.

        Derived from the TCP pose: its y axis is the closing direction, its origin
        lies between the two contacts. None when the group has no grasp.
        """
        oMtcp = self.grasp_poses[group] if group < len(self.grasp_poses) else None
        if oMtcp is None or not self.groups[group]:
            return None
        oMobj = self.object_poses[self.groups[group][0]]
        objMtcp = np.linalg.solve(oMobj, np.asarray(oMtcp, dtype=float))
        a = int(np.argmax(np.abs(objMtcp[:3, 1])))
        b, c = self.face_axes(a)
        return a, (float(objMtcp[b, 3]), float(objMtcp[c, 3]))


# --------------------------------------------------------------------- JSON


def json_safe(obj: Any) -> Any:
    """A strictly JSON-serializable copy of ``obj``.

    numpy arrays and scalars become lists and Python numbers, tuples and sets lists,
    paths strings, dataclasses dicts, dict keys strings; NaN becomes ``None`` (``null``)
    and +inf / -inf the strings ``"inf"`` / ``"-inf"``.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [json_safe(v) for v in obj]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return json_safe({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)})
    return str(obj)


# -------------------------------------------------------------------- plots


def _figure(width_in: float, height_in: float):
    """A matplotlib Figure on an Agg canvas (no pyplot, no global backend change)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: Path | None) -> Path | bytes:
    """Write the PNG to ``path``; with ``path=None`` return the PNG's bytes instead."""
    if path is None:
        import io

        buf = io.BytesIO()
        fig.savefig(buf, format="png", metadata={"Software": None})
        return buf.getvalue()
    fig.savefig(path, format="png", metadata={"Software": None})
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
                               markeredgewidth=3, label="chosen grasp")],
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
                for pid, s, e in spans:
                    label = pnames[pid] if 0 <= pid < len(pnames) else str(pid)
                    ax.text(0.5 * (t[s] + t[e - 1]), hi + pad * 0.9, label, ha="center",
                            va="top", fontsize=6, rotation=0, clip_on=True)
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


_PLOTS = {"plot_group": plot_group, "plot_segment_metric": plot_segment_metric,
          "plot_joints": plot_joints, "plot_segmentation": plot_segmentation}


def _draw(art: RunArtifacts, calls: list) -> tuple:
    try:
        return ("ok", [_call(art, c) for c in calls])
    except Exception as e:  # sent back and re-raised in the parent, with the worker's trace
        import traceback

        return ("error", (e, traceback.format_exc()))


def _plot_helper(conn) -> None:
    """A second drawing process, forked by :func:`_plot_worker` once matplotlib is imported."""
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg is None:
            return
        conn.send(_draw(*msg))


def _plot_worker(conn, helpers: int) -> None:
    """Body of a :class:`PlotPool` process.

    Imports matplotlib (the slow part, done while the plan runs), then forks
    ``helpers`` more drawing processes that inherit the imported modules, so that
    only one import competes with the planner for the CPU. Each batch of calls is
    split over itself and its helpers.
    """
    import multiprocessing as mp

    try:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401
    except Exception:  # the draw call will raise the real error
        pass
    ctx = mp.get_context("fork")
    subs = []
    for _ in range(helpers):
        a, b = ctx.Pipe()
        proc = ctx.Process(target=_plot_helper, args=(b,), daemon=True)
        proc.start()
        b.close()
        subs.append((proc, a))
    try:
        while True:
            try:
                msg = conn.recv()
            except EOFError:  # the parent is gone
                return
            if msg is None:
                return
            art, calls = msg
            n = len(subs) + 1
            for k, (_, sub) in enumerate(subs, start=1):
                if calls[k::n]:
                    sub.send((art, calls[k::n]))
            status, mine = _draw(art, calls[0::n])
            results = [None] * len(calls)
            if status == "ok":
                results[0::n] = mine
            for k, (_, sub) in enumerate(subs, start=1):
                if calls[k::n]:
                    st, value = sub.recv()
                    if st == "error" and status == "ok":
                        status, mine = st, value
                    elif st == "ok":
                        results[k::n] = value
            conn.send((status, mine) if status == "error" else ("ok", results))
    finally:
        for proc, sub in subs:
            try:
                sub.send(None)
            except OSError:
                pass
            proc.join(timeout=5)


class PlotPool:
    """Processes that import matplotlib ahead of time and draw the report's plots in parallel.

    Importing matplotlib and drawing the figures costs more than planning a plan;
    started before the pipeline runs, the pool imports it on the other core while
    the plan is computed, then draws the figures on ``workers`` processes. The
    files are the same as drawn in-process. Use as a context manager, or call
    :meth:`close`.
    """

    def __init__(self, workers: int = 2):
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        self._conn, child = ctx.Pipe()
        # not a daemon: it forks its helpers once matplotlib is imported
        self._proc = ctx.Process(target=_plot_worker, args=(child, max(0, workers - 1)))
        self._proc.start()
        child.close()
        self._tickets = 0

    def submit(self, art: RunArtifacts, calls: list[tuple[str, tuple]]) -> int:
        """Start drawing ``calls`` (plot function name, arguments); returns a ticket.

        The pool draws while the caller goes on; :meth:`collect` waits for the results.
        Tickets must be collected in the order they were submitted.
        """
        self._conn.send((art, list(calls)))
        self._tickets += 1
        return self._tickets

    def collect(self, ticket: int) -> list:
        """The results of a :meth:`submit` (paths, or PNG bytes for calls without a path), in order."""
        status, value = self._conn.recv()
        if status == "error":
            err, trace = value
            raise RuntimeError(f"a plot worker failed:\n{trace}") from err
        return value

    def render(self, art: RunArtifacts, calls: list[tuple[str, tuple]]) -> list:
        """Draw ``calls`` and wait for them."""
        return self.collect(self.submit(art, calls))

    def close(self) -> None:
        try:
            self._conn.send(None)
            self._conn.close()
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.kill()

    def __enter__(self) -> PlotPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ------------------------------------------------------------ text report


def _fmt(x: Any, digits: int = 3) -> str:
    """Human text for a number / list / None / 'inf' string."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, str):
        return x
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        x = float(x)
        if math.isnan(x):
            return "n/a"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return f"{x:.{digits}g}" if abs(x) < 1e-3 and x != 0 else f"{x:.{digits}f}"
    if isinstance(x, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_fmt(v, digits) for v in x) + "]"
    return str(x)


def _is_translation(screw: dict) -> bool:
    pitch = screw.get("pitch")
    return pitch in ("inf", "-inf") or (isinstance(pitch, (int, float)) and math.isinf(pitch))


def _feasibility(report: dict) -> tuple[bool | None, str | None]:
    """Overall feasibility and reason: the report's own keys first, then the motion's."""
    feasible = report.get("feasible")
    reason = report.get("reason")
    motion = report.get("motion") or {}
    if feasible is None and motion:
        feasible = motion.get("feasible")
    elif motion and motion.get("feasible") is False:
        feasible = False
    if reason is None and motion:
        reason = motion.get("reason")
    return feasible, reason


def _phase_durations(report: dict, art: RunArtifacts) -> list[float | None]:
    """Duration of each reported phase: its own ``duration_s``, else counted on the trajectory.

    The trajectory's ``phase`` ids index ``phase_names``, assumed in the order of
    ``report["motion"]["phases"]`` (used only when both have the same length).
    """
    phases = (report.get("motion") or {}).get("phases") or []
    out: list[float | None] = [p.get("duration_s") for p in phases]
    traj = art.trajectory
    if traj is not None and len(traj.get("phase_names", [])) == len(phases):
        t = np.asarray(traj["t"], dtype=float)
        dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        ids = np.asarray(traj["phase"]).astype(int)
        for k in range(len(phases)):
            if out[k] is None:
                out[k] = float(np.count_nonzero(ids == k)) * dt
    return out


def _tcp_position(ee_pose) -> str:
    """The translation column of a 4x4 pose given as nested lists, as text."""
    if not ee_pose or len(ee_pose) < 3:
        return "n/a"
    return _fmt([row[3] for row in ee_pose[:3]])


def _blocks(report: dict, art: RunArtifacts, figures: list[tuple[str, Path]]) -> list[tuple]:
    """Document model shared by the Markdown and HTML writers."""
    b: list[tuple] = []
    name = report.get("plan", art.plan_name)
    b.append(("h1", f"Grasp plan report: {name}"))
    feasible, reason = _feasibility(report)
    alpha = report.get("alpha")
    items = [f"Minimum number of grasps alpha = {_fmt(alpha)}, regrasps = "
             f"{_fmt(report.get('regrasps', None if alpha is None else max(0, int(alpha) - 1)))}"]
    partition = report.get("partition") or [list(g) for g in art.groups]
    gammas = report.get("gamma") or []
    for g, members in enumerate(partition):
        gm = gammas[g] if g < len(gammas) else None
        gmin = min((float(x) for x in gm if isinstance(x, (int, float))), default=None) if gm else None
        items.append(f"Grasp {g}: segments {_fmt(list(members))}, gamma_i = {_fmt(gm)}"
                     + (f" (gamma = {_fmt(gmin)})" if gmin is not None else ""))
    if report.get("alpha_executed") is not None:
        items.append(f"On the cells the fingers can grasp: alpha = {report['alpha_executed']}, "
                     f"groups {_fmt(report.get('partition_executed'))}, gamma_i = "
                     f"{_fmt(report.get('gamma_executed'))} (the group pictures show these)")
    if report.get("partition_difference"):
        items.append(f"Why the two differ: {report['partition_difference']}")
    verdict = "not evaluated" if feasible is None else ("FEASIBLE" if feasible else "INFEASIBLE")
    items.append(f"Result: {verdict}" + (f": {reason}" if reason else ""))
    if report.get("certified") is not None:
        items.append(f"Certified infeasible: {report['certificate']}" if report["certified"] else
                     "Not certified: the planner gave up; no check shows the task impossible")
    if "table_height" in report:
        items.append(f"Table height: {_fmt(report['table_height'])} m")
    b.append(("h2", "Summary"))
    b.append(("ul", items))

    segs = report.get("segments") or []
    if segs:
        rows = []
        for i, s in enumerate(segs):
            sc = s.get("screw") or {}
            trans = _is_translation(sc)
            motion = (f"distance {_fmt(sc.get('distance'))} m" if trans
                      else f"angle {_fmt(math.degrees(float(sc['angle'])), 1)} deg"
                      if isinstance(sc.get("angle"), (int, float)) else "n/a")
            g = art.group_of(i)
            rows.append([str(i), str(s.get("kind", "")), _fmt(sc.get("axis")),
                         "-" if trans else _fmt(sc.get("point")),
                         "translation" if trans else _fmt(sc.get("pitch")), motion,
                         _fmt(s.get("candidates")), _fmt(s.get("region_size")),
                         "-" if g is None else str(g)])
        b.append(("h2", "Segments"))
        b.append(("table", ["segment", "kind", "screw axis", "point (m)", "pitch (m/rad)",
                            "angle / distance", "candidates", "region size", "grasp"], rows))

    grasps = report.get("grasps") or []
    if grasps:
        rows = [[str(k), _fmt(gr.get("segments")), _fmt(gr.get("width")),
                 _fmt(gr.get("contacts")), _tcp_position(gr.get("ee_pose"))]
                for k, gr in enumerate(grasps)]
        b.append(("h2", "Grasps"))
        b.append(("table", ["grasp", "segments", "width (m)", "contacts (m)", "TCP position (m)"],
                  rows))

    motion = report.get("motion")
    if motion:
        b.append(("h2", "Motion"))
        items = [f"Feasible: {_fmt(motion.get('feasible'))}"
                 + (f" ({motion['reason']})" if motion.get("reason") else ""),
                 f"Duration: {_fmt(motion.get('duration_s'))} s"]
        for sp in motion.get("splits") or []:
            items.append(f"Group {sp['group']} was split into {sp['into']} (one more regrasp): "
                         f"{sp['reason']}")
        for ins in motion.get("inserted_segments") or []:
            items.append(f"Inserted step {ins['index']} ({ins['kind']}, after segment "
                         f"{ins['after']}): {ins['reason']}")
        for mg in motion.get("merges") or []:
            items.append(f"Groups {mg['groups']} were merged into {mg['into']} (one grasp for "
                         f"both, gamma {_fmt(mg.get('gamma'))}): {mg['reason']}")
        if motion.get("holds_object_at_end"):
            items.append("The robot keeps holding the object at the end: released, it would "
                         "not rest stably (in the air, or tilted on an edge)")
        b.append(("ul", items))
        phases = motion.get("phases") or []
        if phases:
            durs = _phase_durations(report, art)
            rows = [[str(k), str(p.get("name", "")), _fmt(p.get("segments")), _fmt(p.get("ok")),
                     _fmt(durs[k]), _fmt(p.get("min_joint_margin")), _fmt(p.get("min_clearance")),
                     _fmt(p.get("max_path_error"), 4)] for k, p in enumerate(phases)]
            b.append(("table", ["#", "phase", "segments", "ok", "duration (s)",
                                "min joint margin (rad)", "min clearance (m)",
                                "max path error (m)"], rows))
    timings = report.get("timings_s") or {}
    if timings:
        b.append(("h2", "Timings"))
        b.append(("table", ["stage", "time (s)"], [[k, _fmt(v)] for k, v in timings.items()]))
    if figures:
        b.append(("h2", "Figures"))
        for caption, p in figures:
            b.append(("img", caption, p))
    return b


def _md_cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def _render_md(blocks: list[tuple]) -> str:
    out: list[str] = []
    for blk in blocks:
        kind = blk[0]
        if kind == "h1":
            out.append(f"# {blk[1]}\n")
        elif kind == "h2":
            out.append(f"## {blk[1]}\n")
        elif kind == "ul":
            out.extend(f"- {it}" for it in blk[1])
            out.append("")
        elif kind == "table":
            heads, rows = blk[1], blk[2]
            out.append("| " + " | ".join(_md_cell(h) for h in heads) + " |")
            out.append("|" + "|".join("---" for _ in heads) + "|")
            out.extend("| " + " | ".join(_md_cell(c) for c in r) + " |" for r in rows)
            out.append("")
        elif kind == "img":
            out.append(f"![{blk[1]}]({blk[2].name})\n")
            out.append(f"*{blk[1]}*\n")
    return "\n".join(out)


_CSS = """body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1200px;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em 0;font-size:0.9em}
th,td{border:1px solid #bbb;padding:0.25em 0.6em;text-align:left}th{background:#eee}
figure{margin:1em 0}img{max-width:100%;border:1px solid #ddd}figcaption{color:#555}
.bad{color:#b00020;font-weight:bold}.good{color:#1b5e20;font-weight:bold}"""


def _render_html(blocks: list[tuple]) -> str:
    e = html.escape
    title = next((blk[1] for blk in blocks if blk[0] == "h1"), "report")
    out = ["<!DOCTYPE html>", "<html><head><meta charset=\"utf-8\">",
           f"<title>{e(title)}</title><style>{_CSS}</style></head><body>"]
    for blk in blocks:
        kind = blk[0]
        if kind in ("h1", "h2"):
            out.append(f"<{kind}>{e(blk[1])}</{kind}>")
        elif kind == "ul":
            items = []
            for it in blk[1]:
                cls = ' class="bad"' if "INFEASIBLE" in it else (' class="good"' if "FEASIBLE" in it
                                                                  else "")
                items.append(f"<li{cls}>{e(it)}</li>")
            out.append("<ul>" + "".join(items) + "</ul>")
        elif kind == "table":
            heads, rows = blk[1], blk[2]
            out.append("<table><tr>" + "".join(f"<th>{e(h)}</th>" for h in heads) + "</tr>")
            out.extend("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in rows)
            out.append("</table>")
        elif kind == "img":
            data = base64.b64encode(Path(blk[2]).read_bytes()).decode("ascii")
            out.append(f'<figure><img alt="{e(blk[1])}" src="data:image/png;base64,{data}">'
                       f"<figcaption>{e(blk[1])}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _target(call: tuple[str, tuple]) -> Path:
    """The PNG file of a plot call (``plot_joints`` takes it first, the others second)."""
    name, args = call
    return Path(args[0] if name == "plot_joints" else args[1])


def _call(art: RunArtifacts, call: tuple[str, tuple]) -> Path:
    name, args = call
    return _PLOTS[name](art, *args)


def segment_plot_calls(art: RunArtifacts) -> list[tuple[str, tuple]]:
    """The per-segment metric plots, as PNG bytes: they need only the grasp stages, so a
    :class:`PlotPool` can draw them while the robot motion is planned."""
    return [("plot_segment_metric", (s, None)) for s in range(art.n_segments)]


def write_reports(out_dir: str | Path, report: dict, artifacts: RunArtifacts | None,
                  pool: PlotPool | None = None, prerendered: dict | None = None) -> dict[str, Path]:
    """Write ``report.json``, ``report.md``, ``report.html`` and the PNG plots into ``out_dir``.

    Args:
        out_dir: Output folder (created).
        report: The report dict (DESIGN.md section 7 keys; more are kept as they are).
        artifacts: The arrays for the plots; None writes the text reports only.
        pool: Worker processes that draw the plots in parallel (same files as without).
        prerendered: PNG bytes by file name (e.g. from :func:`segment_plot_calls` drawn early).

    Returns:
        Written files by key: ``json``, ``md``, ``html``, ``metric_<i>`` per segment,
        ``group_<g>`` per group, ``joints`` when a trajectory exists.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    safe = json_safe(report)
    files["json"] = out / "report.json"
    files["json"].write_text(json.dumps(safe, indent=2, allow_nan=False) + "\n")
    figures: list[tuple[str, Path]] = []
    if artifacts is not None:
        art = artifacts
        gam = report.get("gamma") or []
        jobs: list[tuple[str, str, tuple]] = []  # (file key, caption, (plot function, args))
        for g in range(len(art.groups)):
            jobs.append((f"group_{g}", f"Grasp {g}: intersection of the regions of segments "
                         f"{list(art.groups[g])}",
                         ("plot_group", (g, out / f"group{g}.png", gam[g] if g < len(gam) else None))))
        for s in range(art.n_segments):
            jobs.append((f"metric_{s}", f"Segment {s} ({art.segment_kinds[s]}): normalized metric "
                         "and grasping region",
                         ("plot_segment_metric", (s, out / f"metric_seg{s}.png"))))
        seg = (report.get("object") or {}).get("segmentation") or {}
        if seg.get("clusters"):
            jobs.append(("segmentation", "The object cut out of the raw scene: its points "
                         "against the table and the other clusters (object.segmentation)",
                         ("plot_segmentation", (seg, out / "segmentation.png"))))
        if art.trajectory is not None:
            # two figures, so that two plot workers draw them at the same time
            names = getattr(art.robot_spec, "arm_joints", None)
            jobs.append(("joints", "Joint positions against their limits",
                         ("plot_joints", (out / "joints.png", names, "position"))))
            jobs.append(("joints_velocity", "Joint velocities against their limits",
                         ("plot_joints", (out / "joints_velocity.png", names, "velocity"))))
        pre = prerendered or {}
        todo = [call for _, _, call in jobs if _target(call).name not in pre]
        if pool is not None:
            pool.render(art, todo)
        else:
            for call in todo:
                _call(art, call)
        for key, caption, call in jobs:
            target = _target(call)
            if target.name in pre:
                target.write_bytes(pre[target.name])
            files[key] = target
            figures.append((caption, target))
    blocks = _blocks(safe, artifacts if artifacts is not None else _EMPTY, figures)
    files["md"] = out / "report.md"
    files["md"].write_text(_render_md(blocks))
    files["html"] = out / "report.html"
    files["html"].write_text(_render_html(blocks))
    logger.info("wrote %d report files into %s", len(files), out)
    return files


_EMPTY = RunArtifacts(
    plan_name="", points_body=np.zeros((0, 3)), extents=np.zeros(3), object_poses=np.zeros((0, 4, 4)),
    table_height=0.0, segment_kinds=(), contacts_body=np.zeros((0, 2, 3)), axis=np.zeros(0, int),
    cell=np.zeros((0, 2), int), grid_shape={}, supported=np.zeros(0, bool), eta=np.zeros((0, 0)),
    eta_n=np.zeros((0, 0)), regions=np.zeros((0, 0), bool), groups=(),
    intersections=np.zeros((0, 0), bool), grasp_poses=(), grasp_widths=())


# ------------------------------------------------------------ simulation

_SIM_MARKS = {"html": ("<!-- simulation -->", "<!-- /simulation -->"),
              "md": ("<!-- simulation -->", "<!-- /simulation -->")}


def add_simulation_section(out_dir: str | Path, items: list[str], heads: list[str],
                           rows: list[list[str]], figure: str | Path) -> dict[str, Path]:
    """Add (or replace) the physics-simulation section of ``report.html`` and ``report.md``
    in ``out_dir`` (:mod:`regrasp_exec.simulate` writes it after the run's reports):
    a list of facts, a table and the figure, between marker comments."""
    out = Path(out_dir)
    blocks = [("h2", "Physics simulation (MuJoCo)"), ("ul", items), ("table", heads, rows),
              ("img", "Object pose error against the plan and slip in the hand",
               Path(figure))]
    page = _render_html(blocks)
    fragments = {"html": page[page.index("<body>") + len("<body>"):page.rindex("</body>")],
                 "md": _render_md(blocks)}
    files = {}
    for key, fragment in fragments.items():
        path = out / f"report.{key}"
        if not path.is_file():
            continue
        begin, end = _SIM_MARKS[key]
        text = path.read_text()
        if begin in text and end in text:
            text = text[:text.index(begin)] + text[text.index(end) + len(end):].lstrip("\n")
        section = f"{begin}\n{fragment.strip()}\n{end}\n"
        if key == "html" and "</body>" in text:
            i = text.rindex("</body>")
            text = text[:i] + section + text[i:]
        else:
            text = text.rstrip("\n") + "\n\n" + section
        path.write_text(text)
        files[key] = path
    return files
