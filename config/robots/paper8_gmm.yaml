# The 8-joint robot of the GMM experiment (Section V-C): links halved to a = 100 mm,
# joints in [-22.5, 22.5] deg.
name: paper_8dof_gmm
joints:  # base to tip, standard DH, SI units (m, rad)
  - {name: j1, a: 0.1, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.39269908169872414, upper: 0.39269908169872414}
  - {name: j2, a: 0.1, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.39269908169872414, upper: 0.39269908169872414}
  - {name: j3, a: 0.1, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.39269908169872414, upper: 0.39269908169872414}
  - {name: j4, a: 0.1, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.39269908169872414, upper: 0.39269908169872414}
  - {name: j5, a: 0.1, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.39269908169872414, upper: 0.39269908169872414}
  - {name: j6, a: 0.1, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.39269908169872414, upper: 0.39269908169872414}
  - {name: j7, a: 0.1, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.39269908169872414, upper: 0.39269908169872414}
  - {name: j8, a: 0.1, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -0.39269908169872414, upper: 0.39269908169872414}
tool: [0.0, 0.0, 0.0]
