# The paper's running example on the Franka Research 3 (robots/fr3.yaml): pivot a CheezIt
# cracker box three times. The same skeleton as cheezit_pivot3.yaml (see there for the keys).
#
# A plan skeleton is an object plus a list of constant-screw motions of that object.
# Units are SI (m, kg); keys ending in _deg are degrees. Unknown keys are errors
# (a typo is reported with the closest valid key), so this file doubles as a reference:
# every key that a plan may hold appears below, commented out where it is optional.
#
# The box stands upright with its long horizontal side (body x, 0.158 m) along world y,
# so its thin side (body y, 0.06 m, the only face pair narrower than the Franka Hand's 0.08 m
# opening) faces the robot. Pivots 1 and 2 roll it over twice toward +y about edges
# parallel to body y, so one grasp on the two big faces can follow both of them.
# Pivot 3 is about a perpendicular edge; there the grip faces are the ones that turn
# toward the table, which is why that pivot only tilts the box by 45 degrees (at 90
# degrees a finger would end up between the box and the table) and needs a regrasp.
name: cheezit-pivot3-fr3      # optional, default: the file name without .yaml
robot: fr3                    # robots/fr3.yaml: the Franka Research 3
# robot_base: {xyz: [0, 0, 0], rpy_deg: [0, 0, 0]}   # default: the robot file's base (world origin)
object:
  shape: box                  # box | cylinder | cloud
  size: [0.158, 0.06, 0.21]   # box: x y z extents in the object's own frame (m)
  mass: 0.411                 # kg (YCB 003 cracker box)
  # initial pose g1 of the box centre in the world: the table top is z = 0, so z = half
  # the height; rpy_deg = roll, pitch, yaw about fixed x, y, z (R = Rz(yaw) Ry(pitch) Rx(roll))
  pose: {xyz: [0.50, -0.15, 0.105], rpy_deg: [0, 0, 90]}
  # Without scan: the box's full surface, sampled on a 2 mm lattice. See
  # cheezit_scan_slide_pivot_pickup.yaml for a synthetic partial scan instead.
environment:
  table_height: 0.0           # m; default: the bottom of the object's bounding box
  friction: {gripper: 0.4, table: 0.3}   # Coulomb coefficients (these are the defaults)
thresholds: {eta: 0.75, gamma: 0.25}     # region and grasp-group thresholds in [0, 1] (defaults)
grid: 0.01                    # m, candidate cell size on the grip faces (default)
motions:
  # pivot: tip the box about the bottom edge whose outward normal is closest to the
  # named world direction (+x -x +y -y); a positive angle tips the top toward it.
  # angle_deg defaults to 90 (the box lands on a side). Each pivot starts where the
  # previous motion left the box.
  - pivot: {edge: +y, angle_deg: 90}   # onto its narrow end: centre y -0.15 -> 0.034, z 0.079
  - pivot: {edge: +y, angle_deg: 90}   # onto its top (upside down): y -> 0.218, z 0.105
  - pivot: {edge: -x, angle_deg: 45}   # perpendicular edge: tilt it toward the robot
