# Domino sugar box: slide, pivot, pickup. Commented reference: cheezit_pivot3.yaml.
name: domino-slide-pivot-pickup
robot: panda
object:
  shape: box
  size: [0.089, 0.038, 0.175]   # m
  mass: 0.514                   # kg
  pose: {xyz: [0.50, -0.13, 0.0875], rpy_deg: [0, 0, 90]}
environment:
  table_height: 0.0
motions:
  - slide: {direction: [0, 1, 0], distance: 0.05}   # along the long side
  - pivot: {edge: +y}
  - pickup: {height: 0.10}
