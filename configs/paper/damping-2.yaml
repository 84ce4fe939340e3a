# Section 4.2.2: reduction of the artificial damping, configuration 2 (contact on m2, force on m1).
name: damping-2
description: >
  Reduction of the artificial damping, configuration 2 (Figs. 5 right, 12, 13): contact on m2,
  force on m1; the damper between the ground and m1 keeps a tenth of its coefficient.
reading: >
  lambda = 10, gamma = 10, alpha^S = 2.5, c = 2, alpha^D / alpha^S = 0.1 as printed. The printed c is
  read as 2 pi c / sqrt(m k) (c / sqrt(m k) = 2 / 2 pi): the stuck mode then has xi* = 5.3 % safe
  and 1.9 % damaged (Appendix B.3 prints 5 % and 2 %).
groups:
  lambda: 10
  gamma: 10
  alpha: 2.5
  c: 2
  c_reading: 2pi_c_over_sqrt_mk
  contact: 2
  driven: 1
damage:
  name: damping-reduction
  damping: {alpha_ratio: 0.1}
