# CheezIt cracker box: slide, pivot, then pick it up (the paper's {slide, pivot, pickup}).
# Commented reference of every key: cheezit_pivot3.yaml.
name: cheezit-slide-pivot-pickup
robot: panda
object:
  shape: box
  size: [0.158, 0.06, 0.21]   # m
  mass: 0.411                 # kg
  pose: {xyz: [0.50, -0.15, 0.105], rpy_deg: [0, 0, 90]}
environment:
  table_height: 0.0
motions:
  - slide: {direction: [0, 1, 0], distance: 0.05}   # along the long side: y -0.15 -> -0.10
  - pivot: {edge: +y, angle_deg: 90}                # onto its narrow end: y -> 0.084, z 0.079
  # pickup: a straight lift along world +z, height in m; no table contact.
  - pickup: {height: 0.10}
