# Pouring from a Spam can: pick it up, then tip it over its top -y edge (contact-free).
# Commented reference of the common keys: cheezit_pivot3.yaml.
name: spam-pour
robot: panda
object:
  shape: box
  size: [0.097, 0.050, 0.082]   # m; only body y (0.050) fits the 0.08 m opening
  mass: 0.370                   # kg
  pose: {xyz: [0.50, -0.05, 0.041], rpy_deg: [0, 0, 0]}
environment:
  table_height: 0.0
motions:
  - pickup: {height: 0.15}      # centre z 0.041 -> 0.191: the top is at z = 0.232
  # A pure rotation (pitch 0) of 100 degrees about the top edge at y = -0.075:
  # the top tips toward -y and the contents leave over that edge.
  - screw: {axis: [1, 0, 0], point: [0.50, -0.075, 0.232], angle_deg: 100}
