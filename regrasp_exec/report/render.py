"""The human report's text: a document model of ``report.json`` rendered as Markdown or HTML.

:func:`report_blocks` turns the (JSON-safe) report dict into blocks (``h1``, ``h2``,
``ul``, ``table``, ``img``); :func:`render_md` and :func:`render_html` write them.
The HTML embeds the PNGs as base64 ``data:`` URIs, so that it stands alone.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from .data import RunArtifacts

__all__ = ["render_html", "render_md", "report_blocks"]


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


def report_blocks(report: dict, art: RunArtifacts, figures: list[tuple[str, Path]]) -> list[tuple]:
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

    scene = report.get("scene") or {}
    obstacles = scene.get("obstacles") or []
    if obstacles:
        closest = {o["index"]: c for o, c in zip(obstacles, scene.get("per_obstacle") or [])
                   if c is not None}
        rows = [[str(o["index"]), o["kind"], _fmt(o["pose"]["xyz"]), _fmt(o["pose"]["rpy_deg"], 1),
                 _fmt(o["size"]), o["source"],
                 (f"{_fmt(closest[o['index']]['distance'])} ({closest[o['index']]['body']})"
                  if o["index"] in closest else "-")] for o in obstacles]
        b.append(("h2", "Obstacles"))
        b.append(("table", ["#", "kind", "position (m)", "rpy (deg)", "size (m)", "source",
                            "closest approach (m)"], rows))
    removed = scene.get("removed") or []
    if removed:
        if not obstacles:
            b.append(("h2", "Obstacles"))
        b.append(("ul", [f"Left out: {r['source']}: {r['reason']}" for r in removed]))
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
            head = ["#", "phase", "segments", "ok", "duration (s)", "min joint margin (rad)",
                    "min clearance (m)", "max path error (m)"]
            if obstacles:
                head.append("nearest obstacle (m)")
                for row, p in zip(rows, phases):
                    c = p.get("obstacle_clearance")
                    row.append("-" if c is None else f"{_fmt(c['distance'])} (obstacle "
                               f"{c['obstacle']}, {c['body']})")
            b.append(("table", head, rows))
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


def render_md(blocks: list[tuple]) -> str:
    """The blocks as Markdown (images by relative file name)."""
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


def render_html(blocks: list[tuple]) -> str:
    """The blocks as one self-contained HTML page (images embedded as base64)."""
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
