# CheezIt cracker box: slide, pivot, slide (the paper's {slide, pivot, slide} skeleton).
# Commented reference of every key: cheezit_pivot3.yaml.
name: cheezit-slide-pivot-slide
robot: panda
object:
  shape: box
  size: [0.158, 0.06, 0.21]   # m; body x is the long horizontal side
  mass: 0.411                 # kg
  pose: {xyz: [0.50, -0.15, 0.105], rpy_deg: [0, 0, 90]}   # upright, long side along world y
environment:
  table_height: 0.0
motions:
  # slide: push along the table; direction is horizontal (z must be 0; it is
  # normalized to unit length), distance in m. The table contact is at the centre
  # of the bottom face with kinetic friction opposing the motion.
  # Both slides go along the box's long side, the way the pivot tips it: the fingers
  # on the two big faces push through friction.
  - slide: {direction: [0, 1, 0], distance: 0.05}   # y -0.15 -> -0.10
  - pivot: {edge: +y}                                # angle_deg 90 by default: onto its narrow end, y -> 0.084
  - slide: {direction: [0, 1, 0], distance: 0.05}   # lying on its end: y 0.084 -> 0.134
