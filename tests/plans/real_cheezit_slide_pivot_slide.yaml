# {slide, pivot, slide} on the REAL partial scan of the CheezIt box (see real_cheezit_pivot3.yaml).
name: real-cheezit-slide-pivot-slide
robot: panda
object:
  shape: cloud
  cloud: ../../plans/data/partial_point_cloud/cheezit_cracker_box.ply
  mass: 0.411                          # kg
motions:
  - slide: {direction: [0, 1, 0], distance: 0.05}   # along the long side, the way it tips
  - pivot: {edge: +y}
  - slide: {direction: [0, 1, 0], distance: 0.05}
