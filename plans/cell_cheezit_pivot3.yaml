# cheezit_pivot3.yaml in a cell that is not empty: the same three pivots of the CheezIt
# box, with a box, a cylinder and an open bin standing on the table around it
# (environment.obstacles). Every check of the motion minds them: the transit (OMPL's
# validity checker), the approach, carry and retreat and the other ways in and out, the
# hand check and the reach screen, the held object, and the plan's own object motion
# (a pivot that swept the box into one of them would be certified infeasible, exit 1).
# report.json lists them under scene.obstacles, with the smallest distance of the robot
# and the object to any of them, also per phase.
name: cell-cheezit-pivot3
robot: panda
object:
  shape: box
  size: [0.158, 0.06, 0.21]   # m
  mass: 0.411                 # kg (YCB 003 cracker box)
  pose: {xyz: [0.50, -0.15, 0.105], rpy_deg: [0, 0, 90]}
environment:
  table_height: 0.0
  obstacles:
    # Each entry has one key, its kind; every pose is in the robot base frame:
    # box: its centre; cylinder: its centre, its axis along its own z; mesh: the file's
    # own origin. rpy_deg defaults to [0, 0, 0].
    # A box behind the object, 10 cm from where the far finger closes on it:
    - box: {size: [0.06, 0.20, 0.18], pose: {xyz: [0.68, 0.05, 0.09], rpy_deg: [0, 0, 10]}}
    # A can to the robot's right of the object's start (the arm passes it at a few mm):
    - cylinder: {radius: 0.035, height: 0.20, pose: {xyz: [0.36, -0.32, 0.10]}}
    # An open bin (STL, OBJ or PLY read with open3d; path relative to this file; its
    # units times scale are metres): 0.16 x 0.12 x 0.08 m, 6 mm walls, origin at the
    # centre of its bottom. A mesh is its surface (the hand may reach into the bin).
    - mesh: {path: data/bin.stl, scale: 1.0, pose: {xyz: [0.30, 0.38, 0.0], rpy_deg: [0, 0, 20]}}
motions:
  - pivot: {edge: +y}                  # onto its narrow end
  - pivot: {edge: +y}                  # onto its top (upside down)
  - pivot: {edge: -x, angle_deg: 45}   # perpendicular edge: tilt it toward the robot
