# The demo (configs/demo.yaml) reduced to one level over the emulated EtherCAT segment, paced at
# 1 kHz: the safe pantograph and the bolted bar removed, 7 N, one repetition, the 0-10 Hz chirp over
# 60 s. `rig acquire configs/demo-ethercat.yaml --yes --realtime` (root) brings the veth pair
# ecm0 <-> ecs0 up, starts `python -m sim.ethercat` per run with the run's scenario and seed, and
# removes what it made at the end (docs/ethercat.md, "A campaign over the emulated segment").
# Each run has an in-process twin: this file with `rig: {backend: sim, plant:
# plant/pantograph.yaml, seed: 1}` runs the same plant, scenario and seed. The seeds (the run
# files' metadata.seed; a test keeps this comment true):
#   safe/L1-7N/rep01 4231886803, bolt-removed/L1-7N/rep01 2742102059
name: demo-ethercat
description: >
  Demo campaign over the emulated EtherCAT segment (EK1100 + EL3356 + EL5101 + EL4132 bound to the
  simulated pantograph, started by rig acquire per run): the safe structure against the bolted bar
  removed at 7 N, one repetition, 0-10 Hz chirp over 60 s.
rig:
  backend: ethercat
  bus: rig/reference.yaml
  seed: 1                  # each run's emulator takes run_seed(seed, run), as the sim backend
  emulator:
    plant: plant/pantograph.yaml
    interface: ecs0        # the emulator's end; the master's is the bus file's (ecm0)
    realtime_priority: 90  # SCHED_FIFO, above the master's loop (80): the slaves are hardware
scenarios:
  - name: safe
    damaged: false
  - name: bolt-removed
    damaged: true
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
