# Section 4.1.1: loss of member connectivity, configuration 1 (contact on m1, force on m2).
name: connectivity-1
description: >
  Loss of member connectivity, configuration 1 (Figs. 4 left, 6, 7; Tables B.1-B.2):
  contact on m1, force on m2; the member delta of mass 2 becomes DOF 3 when damaged.
reading: >
  lambda = 0.1, gamma = 0.1, nu = 0.5, delta = 0.15, alpha = 2.7, c = 0.07, eta = 0.02 as printed.
  The printed c is read as 2 pi c / sqrt(m k) (c / sqrt(m k) = 0.07 / 2 pi = 0.01114): that reading
  gives the stuck-mode damping xi* = 0.52 % of Table B.1 (read as c / sqrt(m k) it would give 3.3 %).
  Safe: m2 = m (1 + delta); damaged: m2 = m, m3 = delta m joined to m2 by nu k and eta c (Eqs. 18-20).
groups:
  lambda: 0.1
  gamma: 0.1
  alpha: 2.7
  c: 0.07
  c_reading: 2pi_c_over_sqrt_mk
  contact: 1
  driven: 2
damage:
  name: connectivity-loss
  connectivity: {nu: 0.5, delta: 0.15, eta: 0.02}
