# {pivot, pivot, pivot} on the CheezIt box of cheezit_pivot3.yaml, straight from a depth
# camera: a raw 320 x 240 depth image in the camera frame, with the table and two other
# boxes in view (synthetic: ray cast by tools/make_scene.py, 1.5 mm range noise). The
# table plane (RANSAC) gives the table height; the object is the cluster nearest to `near`.
name: camera-cheezit-pivot3
robot: panda
object:
  shape: cloud                 # the frame, extents and pose come from the fitted box
  mass: 0.411                  # kg (YCB 003 cracker box)
  depth_image:
    path: data/camera_scene/depth.png   # 16-bit PNG, 0 = no depth; relative to this file
    rgb: data/camera_scene/rgb.png      # optional: colours only (same size)
    fx: 277.1281               # focal lengths (pixels)
    fy: 277.1281
    cx: 159.5                  # principal point (pixels; the first pixel's centre is 0)
    cy: 119.5
    depth_scale: 1000.0        # raw units per metre: millimetres (the default)
  # the camera in the robot base frame (x right, y down, z forward, as open3d / OpenCV):
  # across the table from the robot, 0.62 m up, looking at the box
  camera_pose: {xyz: [1.05, 0.2, 0.62], rpy_deg: [-129.6357, 0.0, 122.4712]}
  near: [0.50, -0.15, 0.10]    # m, robot base frame: the object is the cluster nearest to it
  # crop: {min: [0.2, -0.6, -0.05], max: [1.0, 0.4, 0.5]}   # optional crop box (base frame)
  # voxel: 0.003               # m; default 3 mm on clouds of more than 100 000 points
motions:
  - pivot: {edge: +y}                  # onto its narrow end
  - pivot: {edge: +y}                  # onto its top (upside down)
  - pivot: {edge: -x, angle_deg: 45}   # perpendicular edge: tilt it toward the robot
