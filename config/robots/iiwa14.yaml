# KUKA LBR iiwa 14 R820, standard DH (d1 = 0.36, d3 = 0.42, d5 = 0.4, d7 = 0.126 m)
# and joint limits from the KUKA LBR iiwa specification.
name: iiwa14
joints:  # base to tip, standard DH, SI units (m, rad)
  - {name: iiwa_joint_1, a: 0.0, alpha: -1.5707963267948966, d: 0.36, theta: 0.0, lower: -2.9670597283903604, upper: 2.9670597283903604}
  - {name: iiwa_joint_2, a: 0.0, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -2.0943951023931953, upper: 2.0943951023931953}
  - {name: iiwa_joint_3, a: 0.0, alpha: 1.5707963267948966, d: 0.42, theta: 0.0, lower: -2.9670597283903604, upper: 2.9670597283903604}
  - {name: iiwa_joint_4, a: 0.0, alpha: -1.5707963267948966, d: 0.0, theta: 0.0, lower: -2.0943951023931953, upper: 2.0943951023931953}
  - {name: iiwa_joint_5, a: 0.0, alpha: -1.5707963267948966, d: 0.4, theta: 0.0, lower: -2.9670597283903604, upper: 2.9670597283903604}
  - {name: iiwa_joint_6, a: 0.0, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -2.0943951023931953, upper: 2.0943951023931953}
  - {name: iiwa_joint_7, a: 0.0, alpha: 0.0, d: 0.126, theta: 0.0, lower: -3.0543261909900767, upper: 3.0543261909900767}
tool: [0.0, 0.0, 0.0]
