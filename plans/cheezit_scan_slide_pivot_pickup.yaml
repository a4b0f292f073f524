# CheezIt slide-pivot-pickup from a synthetic PARTIAL scan instead of the full surface:
# the box is "photographed" by a simulated depth camera, so the planner sees only the
# faces that camera sees (like a real RGB-D scan) and fits its own bounding box.
# Commented reference of the other keys: cheezit_pivot3.yaml.
name: cheezit-scan-slide-pivot-pickup
robot: panda
object:
  shape: box
  size: [0.158, 0.06, 0.21]   # m, the true box that is scanned
  mass: 0.411                 # kg
  pose: {xyz: [0.50, -0.15, 0.105], rpy_deg: [0, 0, 90]}
  scan:                       # optional, box/cylinder only
    camera: [0.25, 0.10, 0.60]  # camera position (m, robot base frame); it looks at the object
    resolution: [160, 120]      # image width, height (pixels); default [160, 120]
    noise: 0.001                # std dev of the depth noise (m); default 0.001
    seed: 0                     # noise seed; default 0 (same seed, same cloud)
environment:
  table_height: 0.0
motions:
  - slide: {direction: [0, 1, 0], distance: 0.05}   # along the long side: y -0.15 -> -0.10
  - pivot: {edge: +y, angle_deg: 90}                # onto its narrow end: y -> 0.084, z 0.079
  - pickup: {height: 0.10}
