# Universal Robots UR5, standard DH parameters as published by Universal Robots
# ("DH parameters for calculations of kinematics and dynamics").
# The hardware allows +-360 deg per joint; the working range here is +-180 deg.
name: ur5
joints:  # base to tip, standard DH, SI units (m, rad)
  - {name: shoulder_pan_joint, a: 0.0, alpha: 1.5707963267948966, d: 0.089159, theta: 0.0, lower: -3.141592653589793, upper: 3.141592653589793}
  - {name: shoulder_lift_joint, a: -0.425, alpha: 0.0, d: 0.0, theta: 0.0, lower: -3.141592653589793, upper: 3.141592653589793}
  - {name: elbow_joint, a: -0.39225, alpha: 0.0, d: 0.0, theta: 0.0, lower: -3.141592653589793, upper: 3.141592653589793}
  - {name: wrist_1_joint, a: 0.0, alpha: 1.5707963267948966, d: 0.10915, theta: 0.0, lower: -3.141592653589793, upper: 3.141592653589793}
  - {name: wrist_2_joint, a: 0.0, alpha: -1.5707963267948966, d: 0.09465, theta: 0.0, lower: -3.141592653589793, upper: 3.141592653589793}
  - {name: wrist_3_joint, a: 0.0, alpha: 0.0, d: 0.0823, theta: 0.0, lower: -3.141592653589793, upper: 3.141592653589793}
tool: [0.0, 0.0, 0.0]
