# The demo campaign with a channel table: the load cell (the reference force), the encoder at the
# pan head, and accelerometers on the pan head, at the tip of the diagonal bar and on the frame.
# `rig acquire configs/demo-channels.yaml --yes` then `rig analyze out/demo-channels`.
name: demo-channels
description: >
  The demo (safe against the bolted bar removed at 1, 7 and 13 N, three repetitions, a 60 s
  0-10 Hz chirp) measured at the pan head (driven point), the tip of the diagonal bar and the
  lower frame.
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
output: out/demo-channels
analysis:
  band_hz: [1.0, 7.0]
  confidence: 0.9973
channels:
  - name: force
    quantity: force
    unit: N
    node: pan-head
    direction: +Z
    input: load_cell
    reference: true
    sensor: {make: HBM, model: U9C/100N, serial: "201934"}
    sensitivity: {value: 1.0, unit: mV/V}
    calibration: {date: 2026-03-02, due: 2027-03-02}
    warning: 40.0
    abort: 55.0
  - name: head-displacement
    quantity: displacement
    unit: mm
    node: pan-head
    direction: +Z
    input: encoder
    sensor: {make: Renishaw, model: ATOM DX, serial: A-7712-0031}
    sensitivity: {value: 1000, unit: counts/mm}
    calibration: {date: 2026-01-15, due: 2027-01-15}
    warning: 30.0
    abort: 45.0
  - name: head-acceleration
    quantity: acceleration
    unit: m/s^2
    node: pan-head
    direction: +Z
    input: model
    sensor: {make: PCB, model: 356A15, serial: LW218604}
    sensitivity: {value: 10.2, unit: mV/(m/s^2)}
    calibration: {date: 2026-05-20, due: 2027-05-20}
    noise: 0.002
    resolution: 0.0001
    warning: 20.0
    abort: 40.0
  - name: bar-tip
    quantity: acceleration
    unit: m/s^2
    node: bar-vertical
    direction: +Z
    input: model
    sensor: {make: PCB, model: 352C33, serial: LW260119}
    sensitivity: {value: 10.2, unit: mV/(m/s^2)}
    calibration: {date: 2026-05-20, due: 2027-05-20}
    noise: 0.002
    resolution: 0.0001
    warning: 30.0
    # an abort profile over the chirp's frequency: the bar's resonance (about 4 Hz) may ring
    # up to 60 m/s^2, above 7 Hz 30 m/s^2 ends the run
    abort: {curve: [[0, 60], [5, 60], [7, 30], [10, 30]]}
  - name: frame
    quantity: acceleration
    unit: m/s^2
    node: frame
    direction: +Z
    input: model
    sensor: {make: PCB, model: 356A15, serial: LW218611}
    sensitivity: {value: 10.2, unit: mV/(m/s^2)}
    calibration: {date: 2026-05-20, due: 2027-05-20}
    noise: 0.002
    resolution: 0.0001
