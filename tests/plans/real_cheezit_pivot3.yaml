# {pivot, pivot, pivot} on the REAL partial scan of the CheezIt box (RealSense D415,
# robot base frame; plans/data/partial_point_cloud/ in the repository).
# The frame and the initial pose come from the cloud's fitted bounding box; the table
# is at the box's bottom (about z = 0.18 m in this data set). The box stands near
# (0.20, -0.35) with its long side about 65 degrees from world x, so the edges that
# keep the thin grip faces (about 0.06 m) clear of the table have normals near +-y.
name: real-cheezit-pivot3
robot: panda
object:
  shape: cloud
  cloud: ../../plans/data/partial_point_cloud/cheezit_cracker_box.ply
  mass: 0.411                          # kg (YCB 003, README of the data set)
motions:
  - pivot: {edge: +y}                  # 90 degrees onto its narrow end
  - pivot: {edge: +y}                  # upside down
  - pivot: {edge: +x, angle_deg: 45}   # perpendicular edge: a tilt
