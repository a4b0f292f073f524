# Pivoting a cracker box known only from a point cloud file (a seeded synthetic partial
# scan of a Ritz-like box, 0.19 x 0.05 x 0.14 m, made by tools/make_scan.py).
# Commented reference of the other keys: cheezit_pivot3.yaml.
#
# With shape: cloud the object's frame and initial pose come from the cloud's fitted
# bounding box (x along its longer horizontal side), so there is no size, pose or scan.
# The box stands near (0.52, -0.05) with its long side about 20 degrees from world x.
# Tipping it over toward the robot and back keeps it within reach (rolling it twice
# would carry it 0.33 m); then it is tilted about a perpendicular edge.
name: ritz-cloud-pivot3
robot: panda
object:
  shape: cloud
  cloud: data/ritz_scan.ply   # .ply .pcd .xyz .npy; a relative path is relative to this file
  mass: 0.39                  # kg (assumed: a 388 g box; a cloud carries no mass)
# environment.table_height is left out: the table is at the bottom of the cloud's box.
motions:
  - pivot: {edge: -x}                  # 90 degrees onto its end, toward the robot
  - pivot: {edge: +x}                  # and back up (about the same physical edge)
  - pivot: {edge: -y, angle_deg: 45}   # perpendicular edge: tilt it sideways
