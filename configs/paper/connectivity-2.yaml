# Section 4.1.2: loss of member connectivity, configuration 2 (contact on m2, force on m1).
name: connectivity-2
description: >
  Loss of member connectivity, configuration 2 (Figs. 4 right, 8, 9): contact on m2, force on
  m1; the member delta of mass 2 becomes DOF 3 when damaged.
reading: >
  lambda = 0.1, gamma = 0.1, nu = 0.5, delta = 0.15, alpha = 22, c = 0.01, eta = 0.17 as printed.
  The printed c is read as 2 pi c / sqrt(m k) (c / sqrt(m k) = 0.01 / 2 pi): the stuck mode then
  has xi* = 5.5 % (Appendix B.2 prints 5.8 %) and the damage-induced mode 0.05 % (as printed).
groups:
  lambda: 0.1
  gamma: 0.1
  alpha: 22
  c: 0.01
  c_reading: 2pi_c_over_sqrt_mk
  contact: 2
  driven: 1
damage:
  name: connectivity-loss
  connectivity: {nu: 0.5, delta: 0.15, eta: 0.17}
