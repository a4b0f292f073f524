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
* PNGs (drawn with Pillow, :mod:`.raster`): ``metric_seg<i>.png`` (the
  normalized metric on the grip faces with the grasping region outlined),
  ``group<g>.png`` (the intersection of each grasp group with the chosen grasp)
  and ``joints.png`` (joint positions and velocities against their limits).

Segment and group numbers are 0-based everywhere, as in ``report.json``.

The parts live in :mod:`.data` (:class:`RunArtifacts`, :func:`json_safe`),
:mod:`.plots` (the figures, on :mod:`.raster`'s canvas) and :mod:`.render` (Markdown and
HTML); this module writes the files and re-exports the public names.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from .data import RunArtifacts, json_safe
from .plots import (
    GROUP_COLORS,
    REGION_COLOR,
    plot_group,
    plot_joints,
    plot_segment_metric,
    plot_segmentation,
)
from .render import render_html, render_md, report_blocks

logger = logging.getLogger(__name__)

__all__ = ["GROUP_COLORS", "REGION_COLOR", "RunArtifacts", "add_section",
           "add_simulation_section", "json_safe", "plot_group", "plot_joints", "plot_segment_metric", "plot_segmentation",
           "write_json", "write_reports", "HUMAN_FILES"]


def write_reports(out_dir: str | Path, report: dict, artifacts: RunArtifacts | None,
                  fork=None, prerendered: dict | None = None) -> dict[str, Path]:
    """Write ``report.json``, ``report.md``, ``report.html`` and the PNG plots into ``out_dir``.

    Args:
        out_dir: Output folder (created).
        report: The report dict (DESIGN.md section 7 keys; more are kept as they are).
        artifacts: The arrays for the plots; None writes the text reports only.
        fork: Runs a call in another process: ``fork(fn)`` starts ``fn()`` and returns a
            job whose ``result()`` waits for it and gives ``(True, value)``, or ``(False,
            None)`` when it failed (``executive.forked.Forked``). The joint plots are then
            drawn there while this process draws the others (the same files; when the job
            failed, they are drawn here, where an error is raised).
        prerendered: PNG bytes by file name (``metric_seg<i>.png``), drawn earlier from
            these artifacts' metric: written instead of drawn.

    Returns:
        Written files by key: ``json``, ``md``, ``html``, ``metric_<i>`` per segment,
        ``group_<g>`` per group, ``joints`` when a trajectory exists.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    figures: list[tuple[str, Path]] = []
    joints, job = [], None
    if artifacts is not None:
        art = artifacts
        if art.trajectory is not None:
            names = getattr(art.robot_spec, "arm_joints", None)
            joints = [("joints", "Joint positions against their limits", "position"),
                      ("joints_velocity", "Joint velocities against their limits", "velocity")]

            def draw_joints():
                for key, _, quantity in joints:
                    plot_joints(art, out / f"{key}.png", names, quantity)

            job = fork(draw_joints) if fork is not None else None
        try:
            _draw_others(art, report, out, files, figures, prerendered or {})
        except BaseException:
            if job is not None:
                job.cancel()
            raise
        if joints and (job is None or not job.result()[0]):
            draw_joints()  # here (again, when the other process gave nothing)
        for key, caption, _ in joints:
            files[key] = out / f"{key}.png"
            figures.append((caption, files[key]))
    safe = json_safe(report)
    files["json"] = _dump_json(out, safe)
    blocks = report_blocks(safe, artifacts if artifacts is not None else _EMPTY, figures)
    files["md"] = out / "report.md"
    files["md"].write_text(render_md(blocks))
    files["html"] = out / "report.html"
    files["html"].write_text(render_html(blocks))
    logger.info("wrote %d report files into %s", len(files), out)
    return files


def _draw_others(art: RunArtifacts, report: dict, out: Path, files: dict, figures: list,
                 prerendered: dict) -> None:
    """The group, metric and segmentation plots of :func:`write_reports` (in its order;
    those ``prerendered`` written)."""
    gam = report.get("gamma") or []
    for g in range(len(art.groups)):
        files[f"group_{g}"] = plot_group(art, g, out / f"group{g}.png",
                                         gam[g] if g < len(gam) else None)
        figures.append((f"Grasp {g}: intersection of the regions of segments "
                        f"{list(art.groups[g])}", files[f"group_{g}"]))
    for s in range(art.n_segments):
        path = out / f"metric_seg{s}.png"
        if path.name in prerendered:
            path.write_bytes(prerendered[path.name])
            files[f"metric_{s}"] = path
        else:
            files[f"metric_{s}"] = plot_segment_metric(art, s, path)
        figures.append((f"Segment {s} ({art.segment_kinds[s]}): normalized metric "
                        "and grasping region", files[f"metric_{s}"]))
    seg = (report.get("object") or {}).get("segmentation") or {}
    if seg.get("clusters"):
        files["segmentation"] = plot_segmentation(art, seg, out / "segmentation.png")
        figures.append(("The object cut out of the raw scene: its points against the "
                        "table and the other clusters (object.segmentation)",
                        files["segmentation"]))


def write_json(out_dir: str | Path, report: dict) -> Path:
    """Write ``report.json`` (the report made JSON-safe by :func:`json_safe`) into
    ``out_dir``; returns its path."""
    return _dump_json(Path(out_dir), json_safe(report))


def _dump_json(out: Path, safe: dict) -> Path:
    path = out / "report.json"
    path.write_text(json.dumps(safe, indent=2, allow_nan=False) + "\n")
    return path


#: The files of the human report (:func:`write_reports`), beside report.json.
HUMAN_FILES = ("report.md", "report.html", "metric_seg*.png", "group*.png", "joints*.png",
               "segmentation.png")


_EMPTY = RunArtifacts(
    plan_name="", points_body=np.zeros((0, 3)), extents=np.zeros(3), object_poses=np.zeros((0, 4, 4)),
    table_height=0.0, segment_kinds=(), contacts_body=np.zeros((0, 2, 3)), axis=np.zeros(0, int),
    cell=np.zeros((0, 2), int), grid_shape={}, supported=np.zeros(0, bool), eta=np.zeros((0, 0)),
    eta_n=np.zeros((0, 0)), regions=np.zeros((0, 0), bool), groups=(),
    intersections=np.zeros((0, 0), bool), grasp_poses=(), grasp_widths=())


# ------------------------------------------------------------ simulation

def _marks(name: str) -> tuple[str, str]:
    return f"<!-- {name} -->", f"<!-- /{name} -->"


def add_simulation_section(out_dir: str | Path, items: list[str], heads: list[str],
                           rows: list[list[str]], figure: str | Path) -> dict[str, Path]:
    """Add (or replace) the physics-simulation section of ``report.html`` and ``report.md``
    in ``out_dir`` (:mod:`regrasp_exec.physics.simulate` writes it after the run's reports):
    a list of facts, a table and the figure, between marker comments."""
    return add_section(out_dir, "simulation", "Physics simulation (MuJoCo)", items, heads, rows,
                       figure, "Object pose error against the plan and slip in the hand")


def add_section(out_dir: str | Path, name: str, title: str, items: list[str], heads: list[str],
                rows: list[list[str]], figure: str | Path, caption: str) -> dict[str, Path]:
    """Add (or replace) the section ``name`` of ``report.html`` and ``report.md`` in
    ``out_dir`` (written after the run's reports: the physics check, an execution): a
    title, a list of facts, a table and a figure, between marker comments."""
    out = Path(out_dir)
    blocks = [("h2", title), ("ul", items), ("table", heads, rows), ("img", caption, Path(figure))]
    page = render_html(blocks)
    fragments = {"html": page[page.index("<body>") + len("<body>"):page.rindex("</body>")],
                 "md": render_md(blocks)}
    files = {}
    for key, fragment in fragments.items():
        path = out / f"report.{key}"
        if not path.is_file():
            continue
        begin, end = _marks(name)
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
