# {pivot, pivot, pivot} on the REAL partial scan of the Domino sugar box (RealSense D415,
# robot base frame; plans/data/partial_point_cloud/ in the repository). The box stands
# near (0.41, -0.28) with its long side about 30 degrees from world x: the edges that
# keep the thin grip faces (about 0.04 m) clear of the table have normals near +-x.
name: real-domino-pivot3
robot: panda
object:
  shape: cloud
  cloud: ../../plans/data/partial_point_cloud/domino_sugar_box.ply
  mass: 0.514                          # kg (YCB 004, README of the data set)
motions:
  - pivot: {edge: +x}                  # 90 degrees onto its narrow end
  - pivot: {edge: +x}                  # upside down
  - pivot: {edge: +y, angle_deg: 45}   # perpendicular edge: a tilt
