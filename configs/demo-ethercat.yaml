# The demo (configs/demo.yaml) reduced to one run over the emulated EtherCAT segment, paced at 1 kHz:
# the safe pantograph at 7 N, one repetition, the 0-10 Hz chirp over 60 s. docs/ethercat.md
# ("A campaign over the emulated segment") gives the commands; the emulator binds the same plant,
# scenario and seed as the in-process run of this campaign with `rig: {backend: sim, seed: 1}`:
#   python -m sim.ethercat --iface ecs0 --bus configs/rig/reference.yaml \
#       --plant configs/plant/pantograph.yaml --scenario safe --seed 4231886803 --realtime 50
# 4231886803 = rig.campaign.run_seed(1, safe/L1-7N/rep01) (a test keeps this comment true).
name: demo-ethercat
description: >
  Demo campaign over the emulated EtherCAT segment (EK1100 + EL3356 + EL5101 + EL4132 bound to the
  simulated pantograph): the safe structure at 7 N, one repetition, 0-10 Hz chirp over 60 s.
rig:
  backend: ethercat
  bus: rig/reference.yaml
  seed: 1                  # the seed the emulator's plant derives from (the master does not use it)
scenarios:
  - name: safe
    damaged: false
reference: safe
levels_n: [7]
repetitions: 1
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
output: out/demo-ethercat
analysis:
  band_hz: [1.0, 7.0]
  confidence: 0.9973
