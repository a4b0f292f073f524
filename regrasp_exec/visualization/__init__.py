"""3D view of a run in meshcat: cloud, grasping regions, grasp groups, grippers, the Panda.

The only package that imports meshcat, in three modules: :mod:`.scene`
(:func:`build_scene` fills any meshcat ``Visualizer``; :func:`write_static_html`
records the scene in memory and writes one self-contained page that opens
offline), :mod:`.recorder` (:class:`SceneRecorder`, the in-memory stand-in for
meshcat's server, and the page around its commands) and :mod:`.server`
(:func:`serve` starts a live meshcat server bound to 127.0.0.1 only).

What the scene shows (paths under ``/meshcat``):

* ``table``: the table top; ``clouds/seg<i>``: the object's cloud (light grey)
  at each segment's start pose, ``clouds/final`` at the last pose;
* ``regions/seg<i>``: segment i's grasping region as small yellow squares on
  the grip faces (the paper's figures), at the segment's start pose;
* ``groups/grasp<g>``: the intersection of group g's regions (red, green, blue,
  ...), the chosen TCP frame (triad) and a simple two-finger gripper at the
  group's start pose;
* ``object``: the carried object (box and cloud) and ``robot``: the Panda's
  visual meshes (pinocchio's ``MeshcatVisualizer``), both animated along the
  whole trajectory (meshcat Animation, 25 frames per second by default).

Camera: meshcat 0.3 orbits the origin and has no command for the orbit centre
(``set_cam_target`` exists only in later forks), so the whole scene is drawn
shifted by ``-target`` (the centre of the robot and the object), with the grid
and axes moved along, and the camera placed at a distance that frames it.
"""

from __future__ import annotations

from .recorder import SceneRecorder, static_html
from .scene import CAMERA_FOV_DEG, FPS, build_scene, camera_view, write_static_html
from .server import serve

__all__ = ["CAMERA_FOV_DEG", "FPS", "SceneRecorder", "build_scene", "camera_view", "serve",
           "static_html", "write_static_html"]
