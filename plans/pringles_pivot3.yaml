# {pivot, pivot, pivot} with a Pringles can (diameter 0.075 m, height 0.25 m), synthetic
# partial scan. The pivots tip the can about edges of its bounding box: onto its side,
# back upright about the opposite edge, then a 45 deg tilt about a perpendicular edge.
name: pringles-pivot3
object:
  shape: cylinder
  size: [0.0375, 0.25]        # [radius, height] (m)
  mass: 0.205                 # kg
  pose: {xyz: [0.50, -0.10, 0.125], rpy_deg: [0, 0, 0]}
  scan: {camera: [0.25, 0.10, 0.60], resolution: [160, 120], noise: 0.001, seed: 0}
environment:
  table_height: 0.0
motions:
  - pivot: {edge: +y}                  # onto its side
  - pivot: {edge: -y}                  # back up about the opposite bottom edge
  - pivot: {edge: -x, angle_deg: 45}   # tilt it toward the robot
