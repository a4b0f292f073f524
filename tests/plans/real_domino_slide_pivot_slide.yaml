# {slide, pivot, slide} on the REAL partial scan of the Domino sugar box (see real_domino_pivot3.yaml).
name: real-domino-slide-pivot-slide
robot: panda
object:
  shape: cloud
  cloud: ../../plans/data/partial_point_cloud/domino_sugar_box.ply
  mass: 0.514                          # kg
motions:
  - slide: {direction: [1, 0, 0], distance: 0.05}
  - pivot: {edge: +x}
  - slide: {direction: [1, 0, 0], distance: 0.05}
