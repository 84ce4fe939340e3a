# The reference rig's EtherCAT segment (docs/ethercat.md describes every key).
# EK1100 coupler, EL3356-0010 strain gauge (load cell in the stinger), EL5101 encoder at the
# driven mass, EL4132 +-10 V DAC to the exciter's amplifier.
interface: ecm0            # the master's network interface (the veth end `rig bus virtual up` makes)
cycle_s: 0.001             # 1 kHz
receive_timeout_us: 700    # below the cycle period
watchdog_ms: 100           # process-data watchdog: outputs to 0 V when no frame came for this long
max_bad_cycles: 10         # more consecutive lost frames / working-counter errors end the run
state_check_cycles: 500    # AL states read every this many cycles (and on a working-counter error)
slaves:                    # in bus order; name = SII string 1
  - {name: EK1100, vendor_id: 0x00000002, product_code: 0x044C2C52, revision: 0x00120000}
  - name: EL3356-0010       # the cycle-synchronous variant: the EL3356-0000 updates every 10 ms
    vendor_id: 0x00000002
    product_code: 0x0D1C3052
    revision: 0x0019000A
    startup:               # the load cell (2 mV/V at 100 N) and 1 count = 1 mN: the value is
      - {object: "0x8000:23", type: f32, value: 2.0}     # rated output, mV/V
      - {object: "0x8000:24", type: f32, value: 100.0}   # nominal load, N
      - {object: "0x8000:25", type: f32, value: 0.0}     # zero balance, mV/V
      - {object: "0x8000:27", type: f32, value: 1000.0}  # scale factor: N -> mN
      - {object: "0x8000:01", type: u8, value: 0}        # filter off: its default FIR 50 Hz
                                                         # delays the force 10 ms (36 deg at 10 Hz)
    outputs:               # held in the process data from bring-up on (PDO 0x1600 RMB Control)
      - {object: "0x7000:02", type: u8, value: 1}        # disable calibration: no 150 ms freeze
                                                         # of the value every 3 min mid-run
    record:                # read at bring-up into each run's start record (0x8000 RMB Settings)
      - {object: "0x8000:23", type: f32}  # nominal characteristic value (rated output), mV/V
      - {object: "0x8000:24", type: f32}  # nominal load
      - {object: "0x8000:25", type: f32}  # zero balance, mV/V
      - {object: "0x8000:27", type: f32}  # scale factor
      - {object: "0x8000:01", type: u8}   # Mode0 enable filter
      - {object: "0x8000:11", type: u16}  # Mode0 filter settings (0: FIR 50 Hz)
  - {name: EL5101, vendor_id: 0x00000002, product_code: 0x13ED3052, revision: 0x04000000}
  - {name: EL4132, vendor_id: 0x00000002, product_code: 0x10243052, revision: 0x03FD0000}
signals:                   # SI value = count * scale + offset; each entry named by its object, which
  force:                   # the master finds in the PDO mapping it reads over CoE (docs/ethercat.md)
    slave: EL3356-0010
    object: "0x6000:11"    # RMB Value (INT32), PDO 0x1A01; 1 count = 1 mN (the startup above)
    type: s32
    scale: 1.0e-3
    unit: N
    status:                # RMB Status bits (PDO 0x1A00): set, the cycle is bad, and named
      - {name: overrange, object: "0x6000:02"}
      - {name: data invalid, object: "0x6000:04"}      # e.g. during a self-calibration
      - {name: error, object: "0x6000:07"}
  displacement:            # EL5101, its default "Standard 16 Bit (MDP 511)" 0x1A03 (0.05 mm a count)
    slave: EL5101
    object: "0x6010:11"    # Counter value
    type: u16
    scale: 5.0e-5
    unit: m
    counter: true          # wraps within a run: the master unwraps it
  drive:                   # EL4132 outputs: 2 x s16, +-32767 = +-10 V; channel 1 drives
    slave: EL4132
    object: "0x6411:01"    # Output channel 1, PDO 0x1600
    type: s16
    scale: 3.0518509475997192e-4   # 10 V / 32767
    unit: V
    range: [-32767, 32767]
