"""The scene in memory: :class:`SceneRecorder` keeps meshcat's commands the way meshcat's
server keeps its scene tree, and :func:`static_html` writes the self-contained page that
replays them offline (meshcat's viewer script inlined)."""

from __future__ import annotations

import base64
import functools
from pathlib import Path

import meshcat
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

from ..exceptions import ViewerError

__all__ = ["SceneRecorder", "static_html"]

class SceneRecorder:
    """A stand-in for meshcat's ``ViewerWindow`` that keeps the scene in memory.

    It keeps the same scene tree as meshcat's server (last object, properties,
    transform and animation of every path), so that
    ``meshcat.Visualizer(window=SceneRecorder()).static_html()`` returns a page
    without any server, port or subprocess.
    """

    zmq_url = None
    web_url = None

    def __init__(self, title: str = "regrasp-exec", legend_html: str = "") -> None:
        self.tree = SceneTree()
        self.n_commands = 0
        self.title = title
        self.legend_html = legend_html

    def send(self, command) -> None:
        """Record one meshcat command (anything with ``lower()``)."""
        data = command.lower()
        packed = umsgpack.packb(data)
        kind = data["type"]
        path = [p for p in data.get("path", "").split("/") if p]
        self.n_commands += 1
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ViewerError(f'meshcat command "{kind}" not in [set_object, set_transform, '
                              "set_property, set_animation, delete]")

    def commands(self) -> list[bytes]:
        """The scene as a list of msgpack-encoded commands, in replay order."""
        out: list[bytes] = []
        anims: list[bytes] = []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                anims.append(node.animation)
        return out + anims  # animations last: their targets exist by then

    def get_scene(self) -> str:
        """The static HTML page (what ``Visualizer.static_html()`` returns)."""
        return static_html(self.commands(), self.title, self.legend_html)

    def get_image(self):  # pinocchio checks that the viewer can capture images
        raise ViewerError("a recorded scene has no browser to capture an image from")

    def close(self) -> None:
        """Nothing to close (no server)."""


@functools.lru_cache(maxsize=1)
def _viewer_js() -> str:
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    text = path.read_text(encoding="utf-8")
    return text.replace("</script", "<\\/script")


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#regrasp-legend {{ position: absolute; left: 10px; top: 10px; padding: 6px 10px;
  background: rgba(255,255,255,0.85); font: 13px system-ui, sans-serif; border-radius: 4px;
  pointer-events: none; max-width: 40vw; }}
#regrasp-legend span.sw {{ display: inline-block; width: 12px; height: 12px; margin-right: 4px;
  vertical-align: -1px; border: 1px solid #555; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="regrasp-legend">{legend}</div>
<script>
{viewer_js}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var regraspCommands = [
{commands}
];
(function () {{
  var done = 0, failed = 0;
  for (var k = 0; k < regraspCommands.length; k++) {{
    try {{
      var bin = atob(regraspCommands[k]);
      var bytes = new Uint8Array(bin.length);
      for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
      viewer.handle_command_bytearray(bytes);
      done++;
    }} catch (e) {{ failed++; console.error("command " + k + ": " + e); }}
  }}
  var m = /[#&]t=([0-9.]+)/.exec(window.location.hash);
  if (m && viewer.animator.actions.length) {{  // #t=<s>: show that moment, paused
    viewer.animator.pause();
    viewer.animator.seek(parseFloat(m[1]));
    viewer.animator.display_progress(parseFloat(m[1]));
  }}
  var root = viewer.scene_tree.find(["meshcat"]);
  if (root.children["object"]) {{  // where the animation put the carried object (world, m)
    document.body.setAttribute("data-regrasp-object-position",
                               JSON.stringify(root.children["object"].object.position.toArray()));
  }}
  document.body.setAttribute("data-regrasp-animation-s", String(viewer.animator.duration));
  document.body.setAttribute("data-regrasp-commands", String(done));
  document.body.setAttribute("data-regrasp-failed", String(failed));
  document.body.setAttribute("data-regrasp-nodes", Object.keys(root.children).sort().join(","));
}})();
</script>
</body>
</html>
"""


def static_html(commands: list[bytes], title: str = "regrasp-exec", legend_html: str = "") -> str:
    """A self-contained meshcat page replaying ``commands`` (msgpack bytes) in order.

    The viewer's JavaScript is inlined; the commands are base64 strings decoded
    synchronously at load. After loading, ``<body>`` carries
    ``data-regrasp-commands`` (replayed), ``data-regrasp-failed`` and
    ``data-regrasp-nodes`` (the top-level scene nodes), ``data-regrasp-animation-s``
    (the animation's duration) and ``data-regrasp-object-position`` (the carried
    object's position, world, m), for tests and debugging. Opened as ``page.html#t=2.5``
    the page shows the animation paused at 2.5 s.
    """
    import html as _html

    cmds = ",\n".join(f'"{base64.b64encode(c).decode("ascii")}"' for c in commands)
    return _PAGE.format(title=_html.escape(title), legend=legend_html, viewer_js=_viewer_js(),
                        commands=cmds)

