# A small campaign on the simulated pantograph: two scenarios x three levels x three repetitions,
# a 60 s chirp per run. `rig acquire configs/demo.yaml --yes` then `rig analyze out/demo`.
name: demo
description: >
  Demo campaign on the simulated pantograph: the safe structure against the bolted bar removed, at
  1, 7 and 13 N, three repetitions each, 0-10 Hz chirp over 60 s (Welch segments of 20 s).
rig:
  backend: sim
  plant: plant/pantograph.yaml
  seed: 1
scenarios:
  - name: safe
    damaged: false
  - name: bolt-removed
    instruction: Remove the bolt of the diagonal bar (Fig. 14b of the paper).
    damaged: true
reference: safe
levels_n: [1, 7, 13]
repetitions: 3
friction_force_n: 15
chirp:
  f_start_hz: 0.0
  f_stop_hz: 10.0
  duration_s: 60.0
limits:
  max_force_n: 60.0
  max_displacement_m: 0.05
  max_drive_v: 10.0
  max_drive_slew_v_per_s: 2000.0
ramp_s: 0.5
settle_s: 1.0
output: out/demo
analysis:
  band_hz: [1.0, 7.0]
  confidence: 0.9973
