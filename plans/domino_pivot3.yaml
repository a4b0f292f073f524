# Domino sugar box (YCB 004): pivot, pivot, then a pivot about a perpendicular edge.
# Same skeleton as cheezit_pivot3.yaml (whose comments describe every key).
# Thin side body y (0.038 m) faces the robot; the first two pivots roll the box
# over toward +y, the third tilts it toward the robot (45 degrees: at 90 a finger
# would be caught under the box).
name: domino-pivot3
robot: panda
object:
  shape: box
  size: [0.089, 0.038, 0.175]   # m
  mass: 0.514                   # kg
  pose: {xyz: [0.50, -0.13, 0.0875], rpy_deg: [0, 0, 90]}
environment:
  table_height: 0.0
motions:
  - pivot: {edge: +y, angle_deg: 90}   # onto its narrow end: y -> 0.002, z 0.0445
  - pivot: {edge: +y, angle_deg: 90}   # upside down: y -> 0.134, z 0.0875
  - pivot: {edge: -x, angle_deg: 45}
