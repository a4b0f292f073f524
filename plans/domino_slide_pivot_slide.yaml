# Domino sugar box: slide, pivot, slide. Commented reference: cheezit_pivot3.yaml.
name: domino-slide-pivot-slide
robot: panda
object:
  shape: box
  size: [0.089, 0.038, 0.175]   # m
  mass: 0.514                   # kg
  pose: {xyz: [0.48, -0.10, 0.0875], rpy_deg: [0, 0, 90]}
environment:
  table_height: 0.0
motions:
  - slide: {direction: [1, 0, 0], distance: 0.06}   # x 0.48 -> 0.54
  - pivot: {edge: +y}                                # onto its narrow end: y -> 0.032
  - slide: {direction: [0, 1, 0], distance: 0.06}   # y -> 0.092
