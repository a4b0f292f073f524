"""A live meshcat server bound to 127.0.0.1 only: :func:`serve` starts it in a subprocess
(``python -m regrasp_exec.visualization.server``; meshcat 0.3 itself would listen on every
interface) and fills it with the scene (:func:`.scene.build_scene`)."""

from __future__ import annotations

import atexit
import contextlib
import functools
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import meshcat
import zmq

from ..exceptions import ViewerError
from ..report.write import RunArtifacts
from .scene import FPS, build_scene

logger = logging.getLogger(__name__)

__all__ = ["LoopbackWindow", "serve"]


class LoopbackWindow(meshcat.visualizer.ViewerWindow):
    """Client side of a meshcat server subprocess bound to 127.0.0.1 only.

    Attributes:
        server_proc: The server process (``subprocess.Popen``).
        zmq_url: ZMQ endpoint of the server (``tcp://127.0.0.1:<port>``).
        web_url: The page to open (``http://127.0.0.1:<port>/static/``).
    """

    def __init__(self, server_proc: subprocess.Popen, zmq_url: str, web_url: str,
                 timeout_ms: int = 60000) -> None:  # no super().__init__: it prints
        self.server_proc = server_proc
        self.zmq_url = zmq_url
        self.web_url = web_url
        self.timeout_ms = timeout_ms
        self.connect_zmq()

    def connect_zmq(self) -> None:
        self.zmq_socket = self.context.socket(zmq.REQ)
        self.zmq_socket.setsockopt(zmq.RCVTIMEO, self.timeout_ms)
        self.zmq_socket.setsockopt(zmq.SNDTIMEO, self.timeout_ms)
        self.zmq_socket.setsockopt(zmq.LINGER, 0)
        self.zmq_socket.connect(self.zmq_url)

    def send(self, command) -> None:
        try:
            super().send(command)
        except zmq.ZMQError as e:
            raise ViewerError(f"meshcat server at {self.zmq_url} does not answer ({e})") from None

    def close(self) -> None:
        """Stop the server process and close the socket (idempotent)."""
        with contextlib.suppress(Exception):
            self.zmq_socket.close(linger=0)
        proc = self.server_proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        self.server_proc = None


def _start_server(port: int, timeout_s: float) -> tuple[subprocess.Popen, str, str]:
    cmd = [sys.executable, "-u", "-m", "regrasp_exec.visualization.server", "--serve-port", str(port)]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(Path(__file__).resolve().parents[2])] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env,
                            start_new_session=True)
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout_s
    while len(urls) < 2:
        line = proc.stdout.readline().decode("utf-8", "replace").strip()
        if not line and proc.poll() is not None:
            raise ViewerError(f"meshcat server exited with code {proc.returncode} before it "
                              f"listened (port {port})")
        if "=" in line:
            key, _, value = line.partition("=")
            if key in ("zmq_url", "web_url"):
                urls[key] = value
        if time.monotonic() > deadline:
            proc.kill()
            raise ViewerError(f"meshcat server did not start within {timeout_s:.0f} s")
    proc.stdout.close()
    return proc, urls["zmq_url"], urls["web_url"]


def serve(artifacts: RunArtifacts, port: int = 7000, fps: int = FPS, autoplay: bool = True,
          timeout_s: float = 30.0) -> tuple[meshcat.Visualizer, str]:
    """Start a live meshcat server on 127.0.0.1 and put the scene into it.

    The server (a subprocess) serves HTTP and the websocket on 127.0.0.1 only
    (meshcat 0.3 itself would listen on every interface) and ZMQ on
    ``tcp://127.0.0.1``; when ``port`` is taken the next free port is used.
    Stop it with ``vis.close()`` (also done at exit).

    Args:
        artifacts: The run.
        port: First HTTP port to try.
        fps: Animation frame rate.
        autoplay: Play the animation when a page connects.
        timeout_s: How long to wait for the server to start.

    Returns:
        (the Visualizer, the page URL ``http://127.0.0.1:<port>/static/``).

    Raises:
        ViewerError: When the server does not start or answer.
    """
    proc, zmq_url, web_url = _start_server(port, timeout_s)
    window = LoopbackWindow(proc, zmq_url, web_url)
    atexit.register(window.close)
    vis = meshcat.Visualizer(window=window)
    try:
        build_scene(vis, artifacts, fps=fps, autoplay=autoplay)
    except Exception:
        window.close()
        raise
    logger.info("meshcat scene served at %s", web_url)
    return vis, web_url


# ------------------------------------------------- server subprocess entry


def _serve_main(port: int) -> None:
    """Run meshcat's ZMQ/websocket bridge with every socket on 127.0.0.1 (subprocess)."""
    import meshcat.servers.zmqserver as zs

    class _LoopbackBridge(zs.ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            listen = app.listen
            app.listen = functools.partial(_listen_loopback, listen)  # host-only HTTP/websocket
            return app

    zs.DEFAULT_FILESERVER_PORT = port  # first port tried (this process only)
    bridge = _LoopbackBridge(host="127.0.0.1")
    out = sys.stdout
    out.write(f"zmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}\n")
    out.flush()
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - the pipe is not read any more
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()


def _listen_loopback(listen, port, address="", **kwargs):
    return listen(port, address="127.0.0.1", **kwargs)


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description="meshcat server bound to 127.0.0.1 (internal)")
    parser.add_argument("--serve-port", type=int, default=7000)
    _serve_main(parser.parse_args().serve_port)
