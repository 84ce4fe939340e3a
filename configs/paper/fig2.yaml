# Fig. 2 and Fig. 3 of the paper: the 2-DOF reference model, contact on m1, force on m2.
name: fig2
description: >
  2-DOF reference model of Sections 2.3-2.4 (Figs. 2 and 3): frictional contact on m1,
  harmonic force on the driven point m2.
reading: >
  Groups as printed: lambda = 4, gamma = 5, alpha = 0, xi* = 0.005. xi* = c / (2 sqrt(m k))
  (Eq. 11) fixes c / sqrt(m k) = 0.01; alpha = 0 means no damper between m1 and the ground.
  mu = 1 (static = kinetic), which the paper uses throughout.
groups:
  lambda: 4
  gamma: 5
  alpha: 0
  xi_star: 0.005
  contact: 1
  driven: 2
  mu: 1
