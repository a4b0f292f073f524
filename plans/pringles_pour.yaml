# Pouring from a Pringles can: pick it up, then turn it about its rim (contact-free).
# Commented reference of the common keys: cheezit_pivot3.yaml.
name: pringles-pour
robot: panda
object:
  shape: cylinder
  size: [0.0375, 0.25]        # cylinder: [radius, height] (m); diameter 0.075 < 0.08 opening
  mass: 0.205                 # kg
  pose: {xyz: [0.50, -0.08, 0.125], rpy_deg: [0, 0, 0]}   # standing, axis vertical
environment:
  table_height: 0.0
motions:
  - pickup: {height: 0.10}    # centre z 0.125 -> 0.225: the rim is now at z = 0.35
  # screw: any constant screw. axis: direction (normalized, must be non-zero);
  # point: any point on the axis (m, world); pitch: m of travel along the axis per rad
  # (default 0: a pure rotation); angle_deg: signed, right-handed about axis.
  # Here: about the horizontal line through the rim's -y point, so the top tips
  # toward -y and the can pours over that point of its rim (100 degrees: the
  # opening ends 10 degrees below horizontal).
  - screw: {axis: [1, 0, 0], point: [0.50, -0.1175, 0.35], pitch: 0.0, angle_deg: 100}
