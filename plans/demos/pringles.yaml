# The object of the pouring demonstration (a plan's object: key, without pose)
shape: cylinder
size:
- 0.0375
- 0.25
mass: 0.205
