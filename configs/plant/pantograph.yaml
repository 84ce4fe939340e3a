# A stand-in for the paper's test rig (Section 5): a railway pantograph with dry-friction joints,
# driven at its pan head through a stinger. SI units throughout; docs/plant.md gives every value
# and the analysis behind it (benchmarks/plant_trends.py reproduces the numbers).
name: pantograph
description: >
  Railway pantograph, lumped along the excitation direction: the lower frame on its lifting
  springs and hydraulic damper, the knee, and the 35 kg pan head (the driven point). Three
  unlubricated hinges (two at the base, one at the knee) make 15 N of kinetic friction in series
  from the driven point to the ground. Scenarios: the diagonal bar's bolt removed (the bar's
  vertical and lateral bending become DOFs, near 3.6 and 4.6 Hz) and the hydraulic damper removed
  (the dominant frictionless mode loses half of its damping).
cycle_s: 0.001

structure:
  masses:
    - {name: frame, mass_kg: 10.0}       # lower frame and arms moving with the base hinges
    - {name: knee, mass_kg: 3.0}         # knee joint between lower and upper arms
    - {name: pan-head, mass_kg: 35.0}    # driven point, includes the 0.9 kg diagonal bar
  elements:
    # lifting springs of the base: with the whole structure on them, the frictionless dominant
    # mode at 2.64 Hz; their seals and pivots give half of that mode's damping
    - {name: lifting-spring, between: [frame, ground], stiffness_n_per_m: 17000,
       damping_n_s_per_m: 240}
    # the hydraulic dashpot between base and frame: the other half (18.6 % -> 9.2 % without it)
    - {name: hydraulic-damper, between: [frame, ground], damping_n_s_per_m: 250}
    # lower arms: stiff, so that the knee moves with the frame unless its hinge slips
    - {name: lower-arm, between: [knee, frame], stiffness_n_per_m: 200000, damping_n_s_per_m: 20}
    # upper arms: the pan head on them with every hinge stuck resonates at 5.50 Hz, 2.5 % damped
    - {name: upper-arm, between: [pan-head, knee], stiffness_n_per_m: 41798,
       damping_n_s_per_m: 60.5}
  driven: pan-head
  friction_scatter: 0.1   # the hinges' friction from run to run (relative standard deviation)
  joints:
    - {name: base-hinge-left, mass: frame, static_n: 9.75, kinetic_n: 6.5}
    - {name: base-hinge-right, mass: frame, static_n: 9.75, kinetic_n: 6.5}
    - {name: knee-hinge, mass: knee, static_n: 3.0, kinetic_n: 2.0}

damage:
  bolt-removed:
    description: >
      The bolt of the diagonal bar removed: the bar hangs from the pan head as a cantilever, its
      vertical and lateral bending (1.8 % and 1.7 % damped) at 3.60 and 4.60 Hz with every hinge
      stuck.
    detach:
      - {name: bar-vertical, mass: pan-head, part_mass_kg: 0.6, stiffness_n_per_m: 311,
         damping_n_s_per_m: 0.5}
      - {name: bar-lateral, mass: pan-head, part_mass_kg: 0.3, stiffness_n_per_m: 255,
         damping_n_s_per_m: 0.3}
  damper-removed:
    description: The hydraulic dashpot unpinned.
    scale: [{element: hydraulic-damper, c_factor: 0}]

exciter:
  mode: stinger
  amplifier: {gain_n_per_v: 5.0, bandwidth_hz: 300}
  # a modal shaker's armature on flexures: its dry friction (guides, cable, seals) is small
  actuator: {mass_kg: 1.5, damping_n_s_per_m: 5.0, static_friction_n: 0.05,
             kinetic_friction_n: 0.04}
  stinger: {stiffness_n_per_m: 2.0e5, damping_n_s_per_m: 20}

sensors:
  dac: {bits: 16, range_v: 10.0}
  load_cell: {resolution_n: 5.0e-3, noise_n: 2.0e-3, range_n: 100.0}
  encoder: {resolution_m: 5.0e-5}

ambient: {force_noise_n: 0.1}
