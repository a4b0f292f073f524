"""Headless Chromium for the browser tests: screenshots and DOM dumps of pages.

Uses Debian's ``/usr/bin/chromium`` (``make test`` installs it), software WebGL
(SwiftShader), a fresh profile per call and a virtual time budget, so that a
page's scripts run to completion without a display or a GPU. Every call runs in
its own process group, killed as a whole on timeout.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np

FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--virtual-time-budget=15000",
)
WINDOW = (1280, 800)


def chromium() -> str | None:
    """Path of the Chromium binary, or None."""
    for name in ("chromium", "/usr/bin/chromium"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _run(args: list[str], profile: Path, timeout_s: float) -> subprocess.CompletedProcess:
    exe = chromium()
    if exe is None:
        raise RuntimeError("chromium not found (make test installs Debian's chromium)")
    profile.mkdir(parents=True, exist_ok=True)
    cmd = [exe, *FLAGS, f"--user-data-dir={profile}", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, env=dict(os.environ, HOME=str(profile)))
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # our own process group: chromium and its helpers
        proc.communicate()
        raise
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    return subprocess.CompletedProcess(cmd, proc.returncode, out.decode("utf-8", "replace"),
                                       err.decode("utf-8", "replace"))


def screenshot(url: str, png: Path, profile: Path, timeout_s: float = 150.0) -> np.ndarray:
    """Open ``url``, let its scripts run, save a PNG and return it as an (H,W,3) float array."""
    import matplotlib.image as mpimg

    png = Path(png)
    res = _run([f"--screenshot={png}", f"--window-size={WINDOW[0]},{WINDOW[1]}", url], profile,
               timeout_s)
    if not png.is_file():
        raise RuntimeError(f"no screenshot from chromium (exit {res.returncode}): {res.stderr[-2000:]}")
    return np.asarray(mpimg.imread(png))[..., :3]


def dump_dom(url: str, profile: Path, timeout_s: float = 150.0) -> str:
    """Open ``url``, let its scripts run and return the serialized DOM."""
    res = _run(["--dump-dom", f"--window-size={WINDOW[0]},{WINDOW[1]}", url], profile, timeout_s)
    if "<html" not in res.stdout:
        raise RuntimeError(f"no DOM from chromium (exit {res.returncode}): {res.stderr[-2000:]}")
    return res.stdout


@contextlib.contextmanager
def open_page(url: str, profile: Path):
    """Keep ``url`` open in a headless Chromium (real time) for the duration of the block.

    For live pages whose content arrives over a websocket: capture them from the
    server side (meshcat's ``Visualizer.get_image()``), which renders after every
    earlier message has been processed.
    """
    exe = chromium()
    if exe is None:
        raise RuntimeError("chromium not found (make test installs Debian's chromium)")
    Path(profile).mkdir(parents=True, exist_ok=True)
    flags = [f for f in FLAGS if not f.startswith("--virtual-time-budget")]
    cmd = [exe, *flags, f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}", url]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, env=dict(os.environ, HOME=str(profile)))
    try:
        yield proc
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)


def colour_fraction(img: np.ndarray, rgb: tuple[float, float, float], tol: float = 0.12) -> float:
    """Fraction of pixels within ``tol`` (per channel, 0..1 scale) of ``rgb``."""
    target = np.asarray(rgb, dtype=float)
    return float(np.mean(np.all(np.abs(img - target) <= tol, axis=-1)))
