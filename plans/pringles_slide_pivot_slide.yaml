# {slide, pivot, slide} with a Pringles can, synthetic partial scan.
name: pringles-slide-pivot-slide
object:
  shape: cylinder
  size: [0.0375, 0.25]
  mass: 0.205
  pose: {xyz: [0.50, -0.10, 0.125], rpy_deg: [0, 0, 0]}
  scan: {camera: [0.25, 0.10, 0.60], resolution: [160, 120], noise: 0.001, seed: 0}
environment:
  table_height: 0.0
motions:
  - slide: {direction: [0, 1, 0], distance: 0.05}
  - pivot: {edge: +y}                                # onto its side
  - slide: {direction: [0, 1, 0], distance: 0.05}
