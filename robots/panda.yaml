# Franka Emika Panda, from example-robot-data (URDF + SRDF), with the limits
# published by Franka ("Robot and interface specifications", FCI docs).
name: panda
urdf: example-robot-data/robots/panda_description/urdf/panda.urdf    # relative to example-robot-data's share/
srdf: example-robot-data/robots/panda_description/srdf/panda.srdf
tcp_frame: panda_hand_tcp        # z: approach (out of the hand), y: finger closing direction
hand_frame: panda_hand
arm_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
finger_joints: [panda_finger_joint1, panda_finger_joint2]
links:
  base: panda_link0               # fixed to the world
  shoulder: panda_link1           # may touch a table above the base
  held: [panda_hand, panda_leftfinger, panda_rightfinger]   # may touch the held object
  fingers: [panda_leftfinger, panda_rightfinger]
  flange: panda_link8             # the payload's centre is given in this frame
limits:
  q_min: [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]   # rad
  q_max: [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]         # rad
  v_max: [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100]          # rad/s
  a_max: [15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0]                          # rad/s^2
  j_max: [7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0]         # rad/s^3
q_home: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]           # rad ("ready" pose)
base: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}                     # default base placement in the world
gripper:
  max_opening: 0.08     # m
  e_r: 0.2              # m, soft-finger torsion length of the metric (the paper's SOCP value, not the hand's pads)
  sigma: 0.6            # m, torsional friction coefficient
  f_max: 30.0           # N, per finger
  finger_depth: 0.04    # m, deepest contact below the approach face (TCP 0.045 m beyond the finger base)
  speed: 0.1            # m/s, largest opening rate when closing or opening (the Franka Hand's largest, 0.1 m/s)
  acceleration: 2.0     # m/s^2, of the opening rate (trapezoidal profile; assumed: the Franka Hand does not publish one)
  # the hand as the physics check simulates it (regrasp_exec/physics), not the metric's model:
  grasp_force: 70.0    # N per finger, the force a grasp is commanded (export) and simulated with: the Franka Hand's continuous force (datasheet: 70 N continuous, 140 N max)
  pad_width: 0.0175    # m, the rubber fingertip pad across the finger (example-robot-data panda.urdf "rubber tip" box 17.5 x 15.2 x 18.5 mm; its finger.stl tip 17.5 x 17.7 mm)
  pad_length: 0.0185   # m, the same pad along the approach
  settle_s: 0.1         # s, rest after the fingers move (grasp force builds up / vanishes)
clearance_margin: 0.003   # m: robot links keep this far from the table and from each other (from the object: > 0, the open fingers pass it close)
