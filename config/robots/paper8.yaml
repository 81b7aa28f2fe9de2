# The 8-joint robot of the paper, Section V: alpha 90 deg, a 200 mm, d 0, joints in [-45, 45] deg.
name: paper_8dof
joints:  # base to tip, standard DH, SI units (m, rad)
  - {name: j1, a: 0.2, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.7853981633974483, upper: 0.7853981633974483}
  - {name: j2, a: 0.2, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.7853981633974483, upper: 0.7853981633974483}
  - {name: j3, a: 0.2, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.7853981633974483, upper: 0.7853981633974483}
  - {name: j4, a: 0.2, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.7853981633974483, upper: 0.7853981633974483}
  - {name: j5, a: 0.2, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.7853981633974483, upper: 0.7853981633974483}
  - {name: j6, a: 0.2, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.7853981633974483, upper: 0.7853981633974483}
  - {name: j7, a: 0.2, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.7853981633974483, upper: 0.7853981633974483}
  - {name: j8, a: 0.2, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.7853981633974483, upper: 0.7853981633974483}
tool: [0.0, 0.0, 0.0]
