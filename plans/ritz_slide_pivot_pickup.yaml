# {slide, pivot, pickup} with a Ritz-like cracker box, synthetic partial scan.
name: ritz-slide-pivot-pickup
object:
  shape: box
  size: [0.19, 0.05, 0.14]
  mass: 0.39
  pose: {xyz: [0.50, -0.14, 0.07], rpy_deg: [0, 0, 90]}
  scan: {camera: [0.25, 0.10, 0.60], resolution: [160, 120], noise: 0.001, seed: 0}
environment:
  table_height: 0.0
motions:
  - slide: {direction: [0, 1, 0], distance: 0.05}
  - pivot: {edge: +y}
  - pickup: {height: 0.10}
