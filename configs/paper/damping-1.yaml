# Section 4.2.1: reduction of the artificial damping, configuration 1 (contact on m1, force on m2).
name: damping-1
description: >
  Reduction of the artificial damping, configuration 1 (Figs. 5 left, 10, 11): contact on m1,
  force on m2; the damper between the ground and m1 keeps a tenth of its coefficient.
reading: >
  lambda = 10, gamma = 10, alpha^S = 468, c = 0.03, alpha^D / alpha^S = 0.1 as printed. The printed
  c is read as 2 pi c / sqrt(m k) (c / sqrt(m k) = 0.03 / 2 pi), like the other presets. Appendix B.3
  prints xi* = 0.20 % for this set; this reading gives 0.24 % and the literal reading 1.5 %: neither
  matches, see docs/paper-reproduction.md.
groups:
  lambda: 10
  gamma: 10
  alpha: 468
  c: 0.03
  c_reading: 2pi_c_over_sqrt_mk
  contact: 1
  driven: 2
damage:
  name: damping-reduction
  damping: {alpha_ratio: 0.1}
