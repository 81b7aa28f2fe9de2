# Unimation PUMA 560, standard DH parameters and joint limits from P. Corke,
# "A Robotics Toolbox for MATLAB", IEEE RAM 1996 (mdl_puma560).
name: puma560
joints:  # base to tip, standard DH, SI units (m, rad)
  - {name: j1, a: 0.0, alpha: 1.5707963267948966, d: 0.0, theta: 0.0, lower: -2.792526803190927, upper: 2.792526803190927}
  - {name: j2, a: 0.4318, alpha: 0.0, d: 0.0, theta: 0.0, lower: -3.9269908169872414, upper: 0.7853981633974483}
  - {name: j3, a: 0.0203, alpha: -1.5707963267948966, d: 0.15005, theta: 0.0, lower: -0.7853981633974483, upper: 3.9269908169872414}
  - {name: j4, a: 0.0, alpha: 1.5707963267948966, d: 0.4318, theta: 0.0, lower: -1.9198621771937625, upper: 2.9670597283903604}
  - {name: j5, a: 0.0, alpha: -1.5707963267948966, d: 0.0, theta: 0.0, lower: -1.7453292519943295, upper: 1.7453292519943295}
  - {name: j6, a: 0.0, alpha: 0.0, d: 0.0, theta: 0.0, lower: -4.642575810304916, upper: 4.642575810304916}
tool: [0.0, 0.0, 0.0]
