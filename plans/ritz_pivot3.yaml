# {pivot, pivot, pivot} with a Ritz-like cracker box (0.19 x 0.05 x 0.14 m), seen by a
# synthetic partial scan (like the paper's RealSense clouds). One of the 12 plans of the
# paper's 48-trial simulation setup (see README: regrasp sweep).
name: ritz-pivot3
object:
  shape: box
  size: [0.19, 0.05, 0.14]    # m; the thin side (0.05 m) fits the 0.08 m opening
  mass: 0.39                  # kg
  pose: {xyz: [0.50, -0.14, 0.07], rpy_deg: [0, 0, 90]}   # upright, long side along world y
  scan: {camera: [0.25, 0.10, 0.60], resolution: [160, 120], noise: 0.001, seed: 0}
environment:
  table_height: 0.0           # known table plane (a scan's lowest points sit above it)
motions:
  - pivot: {edge: +y}                  # 90 deg onto its narrow end
  - pivot: {edge: +y}                  # and onto its top
  - pivot: {edge: -x, angle_deg: 45}   # perpendicular edge: tilt it toward the robot
