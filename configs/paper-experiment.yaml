# The paper's experiment (Section 5) on the simulated pantograph: three scenarios x seven levels x
# fifteen repetitions. `rig acquire configs/paper-experiment.yaml --yes` then
# `rig analyze out/paper-experiment`; docs/paper-experiment.md gives the measured result beside the
# paper's Section 5.2.
#
# The chirp: 0-10 Hz at 1 kHz (the plant's 1 ms cycle), analysed at 0.05 Hz (Welch segments of
# 20 s, 50 % overlap). A 100 s sweep (0.1 Hz/s) is the shortest that still gives several segments
# (9, each sweeping 2 Hz): 200 s (the default, 19 segments) doubles the campaign's time, and the
# paper's seven levels x fifteen repetitions x three scenarios are 315 runs.
name: paper-experiment
description: >
  The paper's Section 5 on the simulated pantograph: the safe structure, the diagonal bar's bolt
  removed (loss of member connectivity) and the hydraulic damper removed, at seven levels from 1 to
  13 N (beta = 15 N / Q0 from 15 to 1.15), fifteen repetitions each, a 0-10 Hz chirp over 100 s.
rig:
  backend: sim
  plant: plant/pantograph.yaml
  seed: 7
scenarios:
  - name: safe
    damaged: false
  - name: bolt-removed
    instruction: Remove the bolt of the diagonal bar (Fig. 14b of the paper).
    damaged: true
  - name: damper-removed
    instruction: Unpin the hydraulic damper (Fig. 14c of the paper).
    damaged: true
reference: safe
levels_n: [1, 3, 5, 7, 9, 11, 13]
repetitions: 15
friction_force_n: 15
chirp:
  f_start_hz: 0.0
  f_stop_hz: 10.0
  duration_s: 100.0
# The force loop learns each level's drive over the fifteen repetitions, correcting a learned
# profile at once (the default). With the earlier exciter (0.5 / 0.4 N of actuator friction) that
# drifted at 1 and 3 N and this file slowed it to 4 windows; with the present one (0.05 / 0.04 N)
# the default is the better setting at every level (docs/control.md: 12 repetitions at 1 N stay
# at 0.15-0.26 dB max, against 0.17-0.48 dB over 4 windows).
limits:
  max_force_n: 60.0
  max_displacement_m: 0.05
  max_drive_v: 10.0
  max_drive_slew_v_per_s: 2000.0
ramp_s: 0.5
settle_s: 1.0
output: out/paper-experiment
analysis:
  band_hz: [1.0, 7.0]
  confidence: 0.9973
  resolution_hz: 0.05
