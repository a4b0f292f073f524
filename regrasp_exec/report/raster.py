"""A small raster plotting layer on Pillow: the canvas and axes the report's figures are drawn on.

The report's PNGs are a handful of heat maps, line plots and outlines; drawing them with
Pillow takes a few milliseconds each, where matplotlib took half a second a figure and a
second to import. Everything is drawn at :data:`SUPERSAMPLE` times the final size and
reduced at the end (a box filter), so lines and text come out anti-aliased.

* :class:`Canvas`: a white figure, ``width`` x ``height`` pixels (100 pixels an inch:
  text sizes are points, as in matplotlib), with text (any rotation by 90 degrees,
  several lines), lines (solid or dashed), rectangles, polygons, dots and pasted images;
  :meth:`Canvas.png` gives the PNG's bytes.
* :class:`Axes`: a data rectangle on a canvas (``xlim`` x ``ylim`` onto a pixel box,
  optionally with equal scales), with ticks, labels, a frame and a title.
* :func:`nice_ticks`: tick values at 1, 2, 2.5 or 5 times a power of ten.
* :func:`legend`: rows of swatches with their labels.

The text font is DejaVu Sans, from matplotlib's data (a dependency of the project) or
the system's fonts; Pillow's own font when neither is found. The output is the same
bytes for the same input.
"""

from __future__ import annotations

import functools
import importlib.util
import io
import math
from pathlib import Path

import numpy as np

__all__ = ["Axes", "Canvas", "PNG_COMPRESS_LEVEL", "SUPERSAMPLE", "font_path", "hatch_mask",
           "legend", "nice_ticks", "rgb", "tick_labels"]

#: Drawing scale: everything is drawn this many times larger, then reduced (anti-aliasing).
SUPERSAMPLE = 2
#: Pixels an inch of the final image: text sizes are points (1/72 in), as in matplotlib.
DPI = 100.0
#: zlib level of the PNGs: flat colours and lines compress well at any level; 3 is fast.
PNG_COMPRESS_LEVEL = 3

_FONT_FILE = "DejaVuSans.ttf"
_SYSTEM_FONTS = ("/usr/share/fonts/truetype/dejavu", "/usr/share/fonts/dejavu",
                 "/usr/share/fonts/TTF")


@functools.lru_cache(maxsize=1)
def font_path() -> str | None:
    """The DejaVu Sans file: matplotlib's copy (found without importing matplotlib), else a
    system font folder's; None when there is none (Pillow's own font is used then)."""
    spec = importlib.util.find_spec("matplotlib")
    places = [Path(p) / "mpl-data" / "fonts" / "ttf" for p in
              (spec.submodule_search_locations or [])] if spec else []
    places += [Path(p) for p in _SYSTEM_FONTS]
    for folder in places:
        if (folder / _FONT_FILE).is_file():
            return str(folder / _FONT_FILE)
    return None


@functools.lru_cache(maxsize=64)
def _font(px: int):
    from PIL import ImageFont

    path = font_path()
    if path is None:
        return ImageFont.load_default(px)
    return ImageFont.truetype(path, px, layout_engine=ImageFont.Layout.BASIC)


def _font_pt(size_pt: float):
    return _font(max(1, round(size_pt * DPI / 72.0 * SUPERSAMPLE)))


def rgb(color) -> tuple[int, int, int]:
    """An RGB triple from ``"#rrggbb"``, a grey level as a string (``"0.6"``, as matplotlib),
    a name among black / white, or a triple of 0-255 integers or 0-1 floats."""
    if isinstance(color, str):
        if color.startswith("#") and len(color) == 7:
            return tuple(int(color[i:i + 2], 16) for i in (1, 3, 5))
        if color in ("black", "k"):
            return (0, 0, 0)
        if color in ("white", "w"):
            return (255, 255, 255)
        grey = round(255 * float(color))
        return (grey, grey, grey)
    c = tuple(color)[:3]
    if all(isinstance(v, (int, np.integer)) for v in c):
        return tuple(int(v) for v in c)
    return tuple(round(255 * float(v)) for v in c)


def nice_ticks(lo: float, hi: float, most: int = 6) -> np.ndarray:
    """Tick values within ``[lo, hi]``, evenly spaced at 1, 2, 2.5 or 5 times a power of ten:
    the finest such spacing that gives at most ``most`` ticks (and at least two where the
    interval allows)."""
    lo, hi = float(min(lo, hi)), float(max(lo, hi))
    span = hi - lo
    if not math.isfinite(span) or span <= 0.0:
        return np.array([lo])
    for k in range(math.floor(math.log10(span / max(most, 1))) - 1,
                   math.floor(math.log10(span)) + 2):
        for m in (1.0, 2.0, 2.5, 5.0):
            step = m * 10.0 ** k
            first = math.ceil(lo / step - 1e-9)
            last = math.floor(hi / step + 1e-9)
            if last - first + 1 <= most:
                return np.arange(first, last + 1) * step
    return np.array([lo, hi])


def tick_labels(ticks: np.ndarray) -> list[str]:
    """Labels of evenly spaced ticks, with the decimals their spacing needs (a minus sign, not
    a hyphen, before negative values)."""
    ticks = np.asarray(ticks, dtype=float)
    if ticks.size > 1:
        step = float(np.min(np.diff(ticks)))
        digits = 0
        while digits < 6 and abs(step * 10 ** digits - round(step * 10 ** digits)) > 1e-6:
            digits += 1
    else:
        digits = 0 if ticks.size == 0 or float(ticks[0]).is_integer() else 2
    out = []
    for v in ticks:
        v = 0.0 if abs(v) < 1e-12 else float(v)
        out.append(f"{v:.{digits}f}".replace("-", "\u2212"))
    return out


def hatch_mask(height: int, width: int, spacing: int, thickness: int) -> np.ndarray:
    """A (height, width) boolean mask of diagonal lines rising to the right (``///``)."""
    return ((np.arange(width)[None, :] + np.arange(height)[:, None]) % max(1, spacing)) < thickness


class Canvas:
    """A white figure of ``width`` x ``height`` pixels; coordinates are pixels of the final
    image from its top left corner (floats; drawn at :data:`SUPERSAMPLE` times the size)."""

    def __init__(self, width: float, height: float):
        from PIL import Image, ImageDraw

        self.width, self.height = float(width), float(height)
        self.image = Image.new("RGB", (round(width * SUPERSAMPLE), round(height * SUPERSAMPLE)),
                               (255, 255, 255))
        self.draw = ImageDraw.Draw(self.image)

    # ------------------------------------------------------------ text

    def text_size(self, text: str, size: float = 10.0) -> tuple[float, float]:
        """Width and height (final pixels) of ``text`` (its lines) at ``size`` points."""
        font = _font_pt(size)
        lines = text.split("\n")
        w = max(font.getlength(s) for s in lines) / SUPERSAMPLE
        return w, self._line_height(size) * len(lines) / SUPERSAMPLE

    @staticmethod
    def _line_height(size: float) -> float:
        return 1.2 * size * DPI / 72.0 * SUPERSAMPLE

    def text(self, x: float, y: float, text: str, size: float = 10.0, color="black",
             ha: str = "center", va: str = "center", rotation: int = 0) -> tuple:
        """Draw ``text`` (lines split at ``\\n``, each centred when ``ha`` is ``center``) with
        its box aligned to ``(x, y)`` by ``ha`` (left, center, right) and ``va`` (top,
        center, bottom); ``rotation`` 0 or 90 (reading upwards). Returns the box drawn
        ``(x0, y0, x1, y1)`` in final pixels."""
        from PIL import Image, ImageDraw

        font = _font_pt(size)
        lines = text.split("\n")
        lh = self._line_height(size)
        widths = [font.getlength(s) for s in lines]
        w, h = max(widths), lh * len(lines)
        tile = Image.new("L", (max(1, math.ceil(w)), max(1, math.ceil(h))), 0)
        d = ImageDraw.Draw(tile)
        ascent = 0.5 * (lh - sum(font.getmetrics()))  # the line's extra height, split
        for i, (s, sw) in enumerate(zip(lines, widths, strict=True)):
            x0 = {"left": 0.0, "center": 0.5 * (w - sw), "right": w - sw}[ha]
            d.text((x0, i * lh + ascent), s, font=font, fill=255)
        if rotation == 90:
            tile = tile.transpose(Image.Transpose.ROTATE_90)
        elif rotation != 0:
            raise ValueError(f"rotation {rotation} not in [0, 90]")
        tw, th = tile.size
        fx = {"left": 0.0, "center": 0.5, "right": 1.0}[ha]
        fy = {"top": 0.0, "center": 0.5, "bottom": 1.0}[va]
        px = round(x * SUPERSAMPLE - fx * tw)
        py = round(y * SUPERSAMPLE - fy * th)
        self.image.paste(Image.new("RGB", tile.size, rgb(color)), (px, py), tile)
        return (px / SUPERSAMPLE, py / SUPERSAMPLE, (px + tw) / SUPERSAMPLE,
                (py + th) / SUPERSAMPLE)

    # ------------------------------------------------------------ shapes

    def line(self, xy, color="black", width: float = 1.0, dash: tuple[float, float] | None = None) -> None:
        """A polyline through the (N, 2) points ``xy``; ``dash`` (on, off) lengths in pixels."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2) * SUPERSAMPLE
        if len(pts) < 2:
            return
        w = max(1, round(width * SUPERSAMPLE))
        fill = rgb(color)
        if dash is None:
            self.draw.line(pts.ravel().tolist(), fill=fill, width=w,
                           joint="curve" if len(pts) > 2 else None)
            return
        on, off = (max(1.0, d * SUPERSAMPLE) for d in dash)
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            length = float(np.hypot(*(b - a)))
            if length == 0.0:
                continue
            u = (b - a) / length
            s = 0.0
            while s < length:
                e = min(s + on, length)
                self.draw.line([tuple(a + s * u), tuple(a + e * u)], fill=fill, width=w)
                s = e + off

    def rect(self, x0: float, y0: float, x1: float, y1: float, fill=None, outline=None,
             width: float = 1.0, dash: tuple[float, float] | None = None) -> None:
        """An axis-aligned rectangle between two corners (pixels)."""
        xa, xb = sorted((x0, x1))
        ya, yb = sorted((y0, y1))
        if fill is not None:
            self.draw.rectangle([xa * SUPERSAMPLE, ya * SUPERSAMPLE, xb * SUPERSAMPLE,
                                 yb * SUPERSAMPLE], fill=rgb(fill))
        if outline is not None:
            self.line([(xa, ya), (xb, ya), (xb, yb), (xa, yb), (xa, ya)], outline, width, dash)

    def polygon(self, xy, fill=None, outline=None, width: float = 1.0) -> None:
        """A closed polygon through the (N, 2) points ``xy`` (pixels)."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(pts) < 3:
            return
        if fill is not None:
            self.draw.polygon([tuple(p) for p in pts * SUPERSAMPLE], fill=rgb(fill))
        if outline is not None:
            self.line(np.vstack([pts, pts[:1]]), outline, width)

    def dots(self, xy, color, size: float = 1.5) -> None:
        """Square dots of ``size`` pixels at the (N, 2) points ``xy`` (many at once)."""
        pts = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(pts) == 0:
            return
        from PIL import Image

        k = max(1, round(size * SUPERSAMPLE))
        W, H = self.image.size
        ij = np.round(pts * SUPERSAMPLE - 0.5 * k).astype(int)
        mask = np.zeros((H, W), dtype=bool)
        for dx in range(k):
            for dy in range(k):
                x, y = ij[:, 0] + dx, ij[:, 1] + dy
                ok = (x >= 0) & (x < W) & (y >= 0) & (y < H)
                mask[y[ok], x[ok]] = True
        self.image.paste(Image.new("RGB", (W, H), rgb(color)), (0, 0),
                         Image.fromarray(mask.astype(np.uint8) * 255, "L"))

    def paste(self, pixels: np.ndarray, box: tuple[float, float, float, float],
              mask: np.ndarray | None = None) -> None:
        """Paste the (h, w, 3) uint8 image ``pixels`` stretched (nearest pixel) over ``box``
        ``(x0, y0, x1, y1)``; ``mask`` (h', w') booleans, stretched the same way, limits it."""
        from PIL import Image

        x0, y0, x1, y1 = (round(v * SUPERSAMPLE) for v in box)
        size = (max(1, x1 - x0), max(1, y1 - y0))
        tile = Image.fromarray(np.ascontiguousarray(pixels, dtype=np.uint8), "RGB")
        tile = tile.resize(size, Image.Resampling.NEAREST)
        m = None
        if mask is not None:
            m = Image.fromarray(np.asarray(mask, dtype=np.uint8) * 255, "L").resize(
                size, Image.Resampling.NEAREST)
        self.image.paste(tile, (x0, y0), m)

    def hatch(self, box: tuple[float, float, float, float], mask: np.ndarray, color="0.6",
              spacing: float = 7.0, width: float = 0.8) -> None:
        """Diagonal hatching (``///``) over ``box`` where the (h, w) booleans ``mask``,
        stretched over the box, are True."""
        from PIL import Image

        if not np.any(mask):
            return
        x0, y0, x1, y1 = (round(v * SUPERSAMPLE) for v in box)
        size = (max(1, x1 - x0), max(1, y1 - y0))
        where = np.asarray(Image.fromarray(np.asarray(mask, dtype=np.uint8) * 255, "L").resize(
            size, Image.Resampling.NEAREST)) > 0
        lines = hatch_mask(size[1], size[0], round(spacing * SUPERSAMPLE),
                           max(1, round(width * SUPERSAMPLE)))
        m = Image.fromarray((where & lines).astype(np.uint8) * 255, "L")
        self.image.paste(Image.new("RGB", size, rgb(color)), (x0, y0), m)

    # ------------------------------------------------------------ output

    def png(self) -> bytes:
        """The figure as PNG bytes (reduced to its final size)."""
        buf = io.BytesIO()
        self.image.reduce(SUPERSAMPLE).save(buf, format="PNG", compress_level=PNG_COMPRESS_LEVEL)
        return buf.getvalue()

    def save(self, path: str | Path | None) -> Path | bytes:
        """Write the PNG to ``path``; with ``path=None`` return its bytes instead."""
        data = self.png()
        if path is None:
            return data
        path = Path(path)
        path.write_bytes(data)
        return path


class Axes:
    """The data rectangle ``xlim`` x ``ylim`` drawn on ``box`` ``(left, top, right, bottom)``
    pixels of ``canvas``; ``equal``: one scale for both axes, the box shrunk about its centre
    to fit (as matplotlib's ``aspect="equal"``)."""

    def __init__(self, canvas: Canvas, box: tuple[float, float, float, float],
                 xlim: tuple[float, float], ylim: tuple[float, float], equal: bool = False):
        self.canvas = canvas
        left, top, right, bottom = (float(v) for v in box)
        self.xlim = (float(xlim[0]), float(xlim[1]))
        self.ylim = (float(ylim[0]), float(ylim[1]))
        dx = max(self.xlim[1] - self.xlim[0], 1e-12)
        dy = max(self.ylim[1] - self.ylim[0], 1e-12)
        if equal:
            scale = min((right - left) / dx, (bottom - top) / dy)
            cx, cy = 0.5 * (left + right), 0.5 * (top + bottom)
            left, right = cx - 0.5 * scale * dx, cx + 0.5 * scale * dx
            top, bottom = cy - 0.5 * scale * dy, cy + 0.5 * scale * dy
        self.box = (left, top, right, bottom)
        self._sx = (right - left) / dx
        self._sy = (bottom - top) / dy
        self._ytick_width = 0.0
        self._xtick_height = 0.0

    def px(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates of data points."""
        left, _, _, bottom = self.box
        return (left + (np.asarray(x, dtype=float) - self.xlim[0]) * self._sx,
                bottom - (np.asarray(y, dtype=float) - self.ylim[0]) * self._sy)

    def pxy(self, xy) -> np.ndarray:
        """(N, 2) pixel points of (N, 2) data points."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        u, v = self.px(xy[:, 0], xy[:, 1])
        return np.column_stack([u, v])

    def image(self, pixels: np.ndarray, extent: tuple[float, float, float, float],
              mask: np.ndarray | None = None) -> None:
        """An (rows, cols, 3) image over the data ``extent`` (x0, x1, y0, y1), row 0 at y0
        (matplotlib's ``origin="lower"``); ``mask`` (rows, cols) limits it."""
        (u0, u1), (v0, v1) = self.px(extent[:2], extent[2:])
        flip = np.asarray(pixels)[::-1]
        self.canvas.paste(flip, (u0, v1, u1, v0), None if mask is None else np.asarray(mask)[::-1])

    def hatch(self, mask: np.ndarray, extent: tuple[float, float, float, float], **kw) -> None:
        """Hatch the cells of the (rows, cols) ``mask`` laid over ``extent`` (row 0 at y0)."""
        (u0, u1), (v0, v1) = self.px(extent[:2], extent[2:])
        self.canvas.hatch((u0, v1, u1, v0), np.asarray(mask)[::-1], **kw)

    def plot(self, x, y, color="#1f77b4", width: float = 1.2, dash=None) -> None:
        u, v = self.px(x, y)
        self.canvas.line(np.column_stack([u, v]), color, width, dash)

    def segments(self, segs, color, width: float = 1.0) -> None:
        """Line segments, each ((x0, y0), (x1, y1)) in data units."""
        for a, b in segs:
            self.canvas.line(self.pxy([a, b]), color, width)

    def hline(self, y: float, color, width: float = 1.0, dash=None) -> None:
        left, _, right, _ = self.box
        _, v = self.px(0.0, y)
        self.canvas.line([(left, float(v)), (right, float(v))], color, width, dash)

    def vline(self, x: float, color, width: float = 1.0, dash=None) -> None:
        _, top, _, bottom = self.box
        u, _ = self.px(x, 0.0)
        self.canvas.line([(float(u), top), (float(u), bottom)], color, width, dash)

    def frame(self, color="black", width: float = 0.8) -> None:
        left, top, right, bottom = self.box
        self.canvas.rect(left, top, right, bottom, outline=color, width=width)

    def xticks(self, ticks, labels: list[str] | None = None, size: float = 10.0) -> None:
        """Tick marks below the box and their labels (``labels`` None: :func:`tick_labels`)."""
        ticks = np.asarray(ticks, dtype=float)
        labels = tick_labels(ticks) if labels is None else labels
        _, _, _, bottom = self.box
        u, _ = self.px(ticks, np.zeros_like(ticks))
        for x, s in zip(u, labels, strict=True):
            self.canvas.line([(x, bottom), (x, bottom + 3.5)], "black", 0.8)
            box = self.canvas.text(x, bottom + 5.0, s, size, ha="center", va="top")
            self._xtick_height = max(self._xtick_height, box[3] - bottom)

    def yticks(self, ticks, labels: list[str] | None = None, size: float = 10.0) -> None:
        """Tick marks left of the box and their labels."""
        ticks = np.asarray(ticks, dtype=float)
        labels = tick_labels(ticks) if labels is None else labels
        left = self.box[0]
        _, v = self.px(np.zeros_like(ticks), ticks)
        for y, s in zip(v, labels, strict=True):
            self.canvas.line([(left - 3.5, y), (left, y)], "black", 0.8)
            box = self.canvas.text(left - 5.0, y, s, size, ha="right", va="center")
            self._ytick_width = max(self._ytick_width, left - box[0])

    def xlabel(self, text: str, size: float = 10.0) -> None:
        left, _, right, bottom = self.box
        self.canvas.text(0.5 * (left + right), bottom + max(self._xtick_height, 4.0) + 3.0,
                         text, size, ha="center", va="top")

    def ylabel(self, text: str, size: float = 10.0) -> None:
        left, top, _, bottom = self.box
        self.canvas.text(left - max(self._ytick_width, 4.0) - 4.0, 0.5 * (top + bottom), text,
                         size, ha="right", va="center", rotation=90)

    def title(self, text: str, size: float = 10.0) -> None:
        left, top, right, _ = self.box
        self.canvas.text(0.5 * (left + right), top - 5.0, text, size, ha="center", va="bottom")


def legend(canvas: Canvas, entries: list[tuple[dict, str]], x: float, y: float,
           ncol: int, size: float = 9.0, align: str = "center", valign: str = "top",
           background: bool = False) -> float:
    """A legend of ``entries`` ``(swatch, label)`` in rows of at most ``ncol`` (fewer where a
    row would be wider than the canvas), each row centred on ``x`` (``align="center"``) or
    starting there (``"left"``), the legend's top (``valign="top"``) or bottom
    (``"bottom"``) at ``y``, on a white box with a grey border when ``background``; returns
    its bottom. A swatch is a dict: ``face`` (fill colour or None), ``edge`` (outline colour),
    ``edge_width``, ``hatch`` (True: ``///``), ``marker`` ``"x"`` (with ``color``), or ``dot``
    (a colour: one point of a scatter)."""
    if not entries:
        return y
    sw, sh, gap, col_gap = 28.0, 10.0, 8.0, 30.0
    widths = [sw + gap + canvas.text_size(label, size)[0] for _, label in entries]
    rows: list[list[int]] = [[]]
    for i, w in enumerate(widths):
        row = rows[-1]
        wide = sum(widths[j] for j in row) + col_gap * len(row) + w
        if row and (len(row) >= ncol or wide > canvas.width - 20.0):
            rows.append([])
        rows[-1].append(i)
    row_w = [sum(widths[i] for i in r) + col_gap * (len(r) - 1) for r in rows]
    row_h = max(sh, canvas.text_size("Ag", size)[1]) + 4.0
    top = y if valign == "top" else y - row_h * len(rows)
    if background:
        x0 = x - 0.5 * max(row_w) if align == "center" else x
        canvas.rect(x0 - 6.0, top - 4.0, x0 + max(row_w) + 6.0, top + row_h * len(rows) + 4.0,
                    fill="white", outline="0.8", width=0.8)
    for k, r in enumerate(rows):
        cx = x - 0.5 * row_w[k] if align == "center" else x
        cy = top + (k + 0.5) * row_h
        for i in r:
            swatch, label = entries[i]
            _swatch(canvas, swatch, cx, cy - 0.5 * sh, cx + sw, cy + 0.5 * sh)
            canvas.text(cx + sw + gap, cy, label, size, ha="left", va="center")
            cx += widths[i] + col_gap
    return top + row_h * len(rows)


def _swatch(canvas: Canvas, s: dict, x0: float, y0: float, x1: float, y1: float) -> None:
    if s.get("marker") == "x":
        cx, cy, r = 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.4 * (y1 - y0)
        color = s.get("color", "black")
        canvas.line([(cx - r, cy - r), (cx + r, cy + r)], color, 2.5)
        canvas.line([(cx - r, cy + r), (cx + r, cy - r)], color, 2.5)
        return
    if s.get("dot") is not None:
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        canvas.rect(cx - 1.5, cy - 1.5, cx + 1.5, cy + 1.5, fill=s["dot"])
        return
    if s.get("face") is not None:
        canvas.rect(x0, y0, x1, y1, fill=s["face"])
    if s.get("hatch"):
        canvas.hatch((x0, y0, x1, y1), np.ones((1, 1), bool), color=s.get("edge", "0.6"))
    if s.get("edge") is not None:
        canvas.rect(x0, y0, x1, y1, outline=s["edge"], width=s.get("edge_width", 1.0))
