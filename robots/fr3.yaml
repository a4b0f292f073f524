# Franka Research 3 with the Franka Hand: URDF and collision meshes of franka_description
# (Apache-2.0, fr3/NOTICE), with the limits Franka publishes in "Limits for Franka
# Research 3" (https://frankarobotics.github.io/docs/robot_specifications.html, the
# FCI documentation's "Control Interface Specification and Robot Limits"; libfranka's
# rate_limiting.h has the same acceleration and jerk limits). The velocity limits are
# the largest ones: Franka lowers them near the position limits (libfranka's
# computeUpperLimitsJointVelocity), which the planner does not model.
name: fr3
files: robot-file                 # urdf / srdf relative to this file's folder
urdf: fr3/fr3.urdf
srdf: fr3/fr3.srdf
tcp_frame: fr3_hand_tcp           # z: approach (out of the hand), y: finger closing direction
hand_frame: fr3_hand
arm_joints: [fr3_joint1, fr3_joint2, fr3_joint3, fr3_joint4, fr3_joint5, fr3_joint6, fr3_joint7]
finger_joints: [fr3_finger_joint1, fr3_finger_joint2]
links:
  base: fr3_link0                 # fixed to the world
  shoulder: fr3_link1             # may touch a table above the base
  held: [fr3_hand, fr3_leftfinger, fr3_rightfinger]   # may touch the held object
  fingers: [fr3_leftfinger, fr3_rightfinger]
  flange: fr3_link8               # the payload's centre is given in this frame
limits:
  q_min: [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159]    # rad
  q_max: [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159]         # rad
  v_max: [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]                          # rad/s
  a_max: [10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0]                          # rad/s^2
  j_max: [5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0, 5000.0]            # rad/s^3
q_home: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]           # rad ("ready" pose)
base: {xyz: [0.0, 0.0, 0.0], rpy_deg: [0.0, 0.0, 0.0]}                     # default base placement in the world
gripper:                # the Franka Hand, as on the Panda
  max_opening: 0.08     # m
  e_r: 0.2              # m, soft-finger torsion length
  sigma: 0.6            # m, torsional friction coefficient
  f_max: 30.0           # N, per finger
  finger_depth: 0.04    # m, deepest contact below the approach face (TCP 0.045 m beyond the finger base)
  speed: 0.1            # m/s, largest opening rate when closing or opening (the Franka Hand's largest, 0.1 m/s)
  acceleration: 2.0     # m/s^2, of the opening rate (trapezoidal profile; assumed: the Franka Hand does not publish one)
  # the hand as the physics check simulates it (regrasp_exec/physics) and execute commands it:
  grasp_force: 70.0    # N per finger: the Franka Hand's continuous force (datasheet: 70 N continuous, 140 N max)
  pad_width: 0.0175    # m, the rubber fingertip pad across the finger (the same Franka Hand as the Panda's)
  pad_length: 0.0185   # m, the same pad along the approach
  settle_s: 0.1         # s, rest after the fingers move (grasp force builds up / vanishes)
clearance_margin: 0.003   # m: robot links keep this far from the table and from each other (from the object: > 0, the open fingers pass it close)
