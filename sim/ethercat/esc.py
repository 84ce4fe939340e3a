"""One emulated EtherCAT slave controller (ESC): registers, AL state machine, SII EEPROM interface,
FMMUs, sync managers, working-counter rules and the process-data watchdog.

Memory: 4 kB of registers (0x0000-0x0FFF) and 4 kB of process RAM (0x1000-0x1FFF); the output
image lives at SM2 (`OUTPUT_SM_START`), the input image at SM3 (`INPUT_SM_START`). Registers
with behaviour (ETG.1000.4 / ESC datasheets):
- 0x0010 station address; 0x0110 DL status (set by the segment from the links);
- 0x0120 AL control -> 0x0130 AL status (INIT 1, PRE_OP 2, SAFE_OP 4, OP 8, error flag 0x10) and
  0x0134 AL status code: INIT->PRE_OP->SAFE_OP->OP one step at a time, any lower state at once; an
  invalid request sets the error flag with 0x0011; PRE_OP->SAFE_OP checks SM2/SM3 against the
  PDOs (0x001D outputs, 0x001E inputs); with the error flag set a higher state needs the
  acknowledge bit (0x10), which clears the error;
- 0x0400 watchdog divider, 0x0420 process-data watchdog: in OP, when no frame has written the
  outputs for (0x0420) x (0x0400 + 2) x 40 ns, the slave falls to SAFE_OP + error, code 0x001B,
  and its outputs go to their safe state (100 ms with the default registers; an EL41x2 whose
  "disable watchdog timer" is set holds its last outputs instead, until the master next writes
  the AL control);
- 0x0502 EEPROM control/status (8-byte reads, never busy), 0x0504 word address, 0x0508 data;
- 0x0600 + 16 i FMMUs (byte-aligned mappings only), 0x0800 + 8 i sync managers (status +5 and
  PDI control +7 read-only);
- the mailbox (a terminal with CoE, from PRE-OP on): a write that reaches the last byte of SM0's
  area is the master's request, answered at once (`sim.ethercat.coe.CoeServer`): SM0 is empty
  again and the reply waits in SM1's area with SM1's status "mailbox full" (bit 3) set, which a
  read of SM1's last byte clears; a toggle of SM1's repeat request (activate bit 1) puts the last
  reply there again and toggles the repeat acknowledge (PDI control bit 1), as SOEM's
  `ecx_mbxreceive` asks after a lost reply.
Working counter per datagram: +1 read, +1 write, +3 read-write (registers); logical: +1 if the
inputs were read, +1 (LWR) or +2 (LRW) if the outputs were written. Inputs are readable from
SAFE_OP on, outputs writable in OP only.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from sim.ethercat.coe import CoeServer
from sim.ethercat.dictionary import assigned, build_dictionary
from sim.ethercat.frames import APRD, APRW, BRD, BRW, FPRD, FPRW, LRD, LRW, LWR
from sim.ethercat.sii import INPUT_SM_START, OUTPUT_SM_START
from sim.ethercat.terminals import DEVICE_TYPE_MDP, MAILBOX_BYTES, Terminal, safe_outputs
from sim.schema.ethercat import AL_CODES, ERROR, INIT, OP, PRE_OP, SAFE_OP, state_text

__all__ = ["AL_CODES", "INIT", "OP", "PRE_OP", "SAFE_OP", "SM0", "SlaveController", "StateListener",
           "state_text"]

MEM_SIZE = 0x2000
EEPROM_BYTES = 2048
_AL_CONTROL, _AL_STATUS, _AL_CODE = 0x0120, 0x0130, 0x0134
_EEP_CONTROL, _EEP_ADDRESS, _EEP_DATA = 0x0502, 0x0504, 0x0508
_EEP_READ64 = 0x0040
_EEP_CMD_ERROR = 0x2000
_WD_DIVIDER, _WD_PDI, _WD_PROCESS = 0x0400, 0x0410, 0x0420
_FMMU0, SM0 = 0x0600, 0x0800  # FMMU0's and SM0's registers; FMMU/SM n's at + 16 n / + 8 n
_N_FMMU, _N_SM = 3, 4
_READONLY = ((0x0000, 0x0010), (0x0110, 0x0112), (_AL_STATUS, 0x0136),
             *((SM0 + 8 * i + 5, SM0 + 8 * i + 6) for i in range(_N_SM)),
             *((SM0 + 8 * i + 7, SM0 + 8 * i + 8) for i in range(_N_SM)))
_SM_FULL = 0x08
_READS = frozenset({APRD, FPRD, BRD})
_READ_WRITES = frozenset({APRW, FPRW, BRW})
_DL_LAST = 0x5611   # port 0 open with communication, ports 1-3 closed (end of the line)
_DL_MIDDLE = 0x5A31  # ports 0 and 1 open with communication
_DL_PDI_WATCHDOG = 0x0002  # "PDI watchdog reloaded": a terminal's application is running
# As a real EK1100 + 6 terminals read (jeffective/gatorcat info.md, a dump of a real segment):
# the coupler 0x5A31 (its E-bus terminals on port 1, X2 OUT on a closed port, no PDI watchdog),
# every terminal but the last 0x5A33, the last 0x5613.

StateListener = Callable[["SlaveController", int, int], None]
"""Called with (slave, old AL status, new AL status) on every AL status change."""


class SlaveController:
    """The ESC of `terminal` at bus position `position` (0-based); `listener` hears AL changes."""

    def __init__(self, terminal: Terminal, position: int, *,
                 listener: StateListener | None = None) -> None:
        self.terminal = terminal
        self.position = position
        self.listener = listener
        image = terminal.sii(serial=0x1000 + position)
        self.eeprom = image + b"\xff" * (EEPROM_BYTES - len(image))
        self.mem = bytearray(MEM_SIZE)
        self.station = 0
        self.fmmus: list[tuple[int, int, int, int]] = []  # (log start, log end, phys, type)
        self.od = build_dictionary(
            device_type=DEVICE_TYPE_MDP, name=terminal.name, hardware="emulated",
            software="emulated", identity=(terminal.vendor_id, terminal.product_code,
                                           terminal.revision, 0x1000 + position),
            pdos=terminal.pdos, rx=terminal.rx, tx=terminal.tx, exclusive=terminal.exclusive,
            own=terminal.objects(), state=lambda: self.state)
        self.coe = CoeServer(self.od, MAILBOX_BYTES) if terminal.mailbox else None
        self._reply = b""  # the last mailbox reply (for a repeat request)
        self.od.listeners.append(lambda index, sub: self._configured())
        self._configured()
        self.now = 0.0  # time of the frame being processed, monotonic s (set by the segment)
        self.last_output_s = 0.0
        self.watchdog_s = 0.0
        self._watchdog_on = False
        self._held = False  # outputs held at their last value since a watchdog expiry
        self._reset_registers()

    def _configured(self) -> None:
        """The process images and safe outputs from the current CoE settings."""
        outputs, inputs = assigned(self.od, self.terminal.pdos)
        self.outputs, self.inputs = outputs, inputs
        self.output_bytes = (sum(p.bits for p in outputs) + 7) // 8
        self.input_bytes = (sum(p.bits for p in inputs) + 7) // 8
        self.safe_outputs = (safe_outputs(self.od.value, len(outputs))
                             if 0x4061 in self.od.objects else bytes(self.output_bytes))

    # -- state --------------------------------------------------------------------------------
    def _reset_registers(self) -> None:
        m = self.mem
        m[0:8] = bytes([0x11, 0x01, 0x02, 0x00, _N_FMMU, _N_SM, 8, 0x0F])  # type .. port descr.
        struct.pack_into("<H", m, 0x0008, 0x0000)  # features: no DC
        m[0x0012:0x0014] = self.eeprom[8:10]  # alias from SII word 4
        m[0x0140:0x0142] = self.eeprom[0:2]   # PDI control from SII word 0
        struct.pack_into("<H", m, 0x0110, self._dl(_DL_LAST))
        struct.pack_into("<HHH", m, _AL_STATUS, INIT, 0, 0)
        struct.pack_into("<H", m, _WD_DIVIDER, 2498)  # 100 us per tick
        struct.pack_into("<H", m, _WD_PDI, 1000)
        struct.pack_into("<H", m, _WD_PROCESS, 1000)
        struct.pack_into("<H", m, _EEP_CONTROL, _EEP_READ64)
        self._watchdog_time()

    @property
    def al_status(self) -> int:
        """AL status register: state | 0x10 if the error flag is set."""
        return self.mem[_AL_STATUS]

    @property
    def state(self) -> int:
        """AL state without the error flag."""
        return self.mem[_AL_STATUS] & 0x0F

    @property
    def al_code(self) -> int:
        """AL status code register."""
        return self.mem[_AL_CODE] | self.mem[_AL_CODE + 1] << 8

    def set_link(self, next_connected: bool) -> None:
        """DL status: port 1 open with communication when a slave follows on the line."""
        struct.pack_into("<H", self.mem, 0x0110,
                         self._dl(_DL_MIDDLE if next_connected else _DL_LAST))

    def _dl(self, ports: int) -> int:
        """DL status: the ports' bits and, for a terminal, its PDI watchdog's."""
        return ports | (_DL_PDI_WATCHDOG if self.terminal.pdi else 0)

    def fall(self, state: int, code: int) -> None:
        """The slave's application drops to `state` with the error flag and AL status `code`
        (a local fault; the watchdog uses it too)."""
        self._set_status(min(state, self.state), True, code)

    def _set_status(self, state: int, error: bool, code: int) -> None:
        old = self.mem[_AL_STATUS]
        new = state | (ERROR if error else 0)
        struct.pack_into("<HHH", self.mem, _AL_STATUS, new, 0, code)
        if state == OP and old & 0x0F != OP:
            self.last_output_s = self.now
        if new != old and self.listener is not None:
            self.listener(self, old, new)

    # -- AL control ---------------------------------------------------------------------------
    def _al_control(self) -> None:
        if self._held:  # the master is back: outputs held after a watchdog expiry are released
            self._held = False
            self._configured()
        value = self.mem[_AL_CONTROL]
        requested, ack = value & 0x0F, value & ERROR
        state, error = self.state, bool(self.mem[_AL_STATUS] & ERROR)
        code = self.al_code
        if ack:
            error, code = False, 0
        elif error and requested > state:
            return
        if requested == state:
            self._set_status(state, error, code)
        elif requested in (INIT, PRE_OP, SAFE_OP) and requested < state:
            self._set_status(requested, error, code)
        elif (state, requested) in ((INIT, PRE_OP), (SAFE_OP, OP)):
            self._set_status(requested, False, 0)
        elif (state, requested) == (PRE_OP, SAFE_OP):
            bad = self._sm_problem()
            if bad:
                self._set_status(state, True, bad)
            else:
                self._set_status(SAFE_OP, False, 0)
        else:
            self._set_status(state, True, 0x0011)

    def _sm_problem(self) -> int:
        """0 if SM2/SM3 match the PDOs, else the AL status code of the first mismatch."""
        for n_bytes, sm, start, code in ((self.output_bytes, 2, OUTPUT_SM_START, 0x001D),
                                         (self.input_bytes, 3, INPUT_SM_START, 0x001E)):
            if not n_bytes:
                continue
            phys, length, _, _, activate = struct.unpack_from("<HHBBB", self.mem, SM0 + 8 * sm)
            if (phys, length, activate & 1) != (start, n_bytes, 1):
                return code
        return 0

    # -- registers ----------------------------------------------------------------------------
    def physical(self, cmd: int, ado: int, frame: bytearray, off: int, n: int) -> int:
        """Serve a register datagram (AP*, FP*, B*) for this slave; return the WKC increment."""
        end = ado + n
        if end > MEM_SIZE:
            return 0
        m = self.mem
        if cmd in _READS:
            if cmd == BRD:
                frame[off:off + n] = (int.from_bytes(frame[off:off + n], "little")
                                      | int.from_bytes(m[ado:end], "little")).to_bytes(n, "little")
            else:
                frame[off:off + n] = m[ado:end]
            if self.coe is not None:
                self._mailbox_read(ado, end)
            return 1
        if cmd in _READ_WRITES:
            old = bytes(m[ado:end])
            self._write(ado, frame[off:off + n])
            frame[off:off + n] = old
            return 3
        self._write(ado, frame[off:off + n])
        return 1

    def _write(self, ado: int, data: bytes | bytearray) -> None:
        end = ado + len(data)
        m = self.mem
        kept = [(a, bytes(m[a:b])) for a, b in _READONLY if a < end and ado < b]
        m[ado:end] = data
        for a, old in kept:
            m[a:a + len(old)] = old
        if ado < 0x0012 and end > 0x0010:
            self.station = m[0x0010] | m[0x0011] << 8
        if ado <= _AL_CONTROL < end:
            self._al_control()
        if ado < _EEP_CONTROL + 2 and end > _EEP_CONTROL:
            self._eeprom_command()
        if ado < _WD_PROCESS + 2 and end > _WD_DIVIDER:
            self._watchdog_time()
        if ado < _FMMU0 + 16 * _N_FMMU and end > _FMMU0:
            self._map_fmmus()
        if ado < SM0 + 8 * _N_SM and end > SM0:
            self._watchdog_time()
            if self.coe is not None and ado <= SM0 + 14 < end:
                self._repeat_request()
        if self.coe is not None:
            self._mailbox_write(ado, end)

    # -- mailbox ------------------------------------------------------------------------------
    def _sm_area(self, sm: int) -> tuple[int, int, bool]:
        """(start, length, activated) of sync manager `sm` as the master programmed it."""
        start, length, _, _, activate = struct.unpack_from("<HHBBB", self.mem, SM0 + 8 * sm)
        return start, length, bool(activate & 1)

    def _mailbox_write(self, ado: int, end: int) -> None:
        start, length, on = self._sm_area(0)
        if not (on and length and ado <= start + length - 1 < end) or self.state < PRE_OP:
            return
        reply = self.coe.handle(bytes(self.mem[start:start + length]))  # type: ignore[union-attr]
        if reply is None:
            return
        self._reply = reply
        self._put_reply()

    def _put_reply(self) -> None:
        start, length, on = self._sm_area(1)
        if not on or not length:
            return
        self.mem[start:start + length] = self._reply[:length].ljust(length, b"\0")
        self.mem[SM0 + 8 + 5] |= _SM_FULL

    def _mailbox_read(self, ado: int, end: int) -> None:
        start, length, _ = self._sm_area(1)
        if length and ado <= start + length - 1 < end:
            self.mem[SM0 + 8 + 5] &= ~_SM_FULL & 0xFF

    def _repeat_request(self) -> None:
        """SM1's repeat request (activate bit 1) toggled: the last reply again, acknowledged."""
        request, ack = self.mem[SM0 + 14] & 0x02, self.mem[SM0 + 15] & 0x02
        if request != ack:
            if self._reply:
                self._put_reply()
            self.mem[SM0 + 15] ^= 0x02

    def _eeprom_command(self) -> None:
        control = self.mem[_EEP_CONTROL] | self.mem[_EEP_CONTROL + 1] << 8
        command = control & 0x0700
        status = _EEP_READ64
        if command == 0x0100:
            word = struct.unpack_from("<I", self.mem, _EEP_ADDRESS)[0]
            chunk = self.eeprom[2 * word:2 * word + 8]
            self.mem[_EEP_DATA:_EEP_DATA + 8] = chunk + b"\xff" * (8 - len(chunk))
        elif command:
            status |= _EEP_CMD_ERROR  # write and reload are not emulated
        struct.pack_into("<H", self.mem, _EEP_CONTROL, status)

    def _watchdog_time(self) -> None:
        divider, ticks = (struct.unpack_from("<H", self.mem, a)[0] for a in (_WD_DIVIDER,
                                                                             _WD_PROCESS))
        self.watchdog_s = ticks * (divider + 2) * 40e-9
        sm2_control = self.mem[SM0 + 16 + 4]
        self._watchdog_on = bool(self.output_bytes and ticks and sm2_control & 0x40)

    def _map_fmmus(self) -> None:
        self.fmmus = []
        for i in range(_N_FMMU):
            log, length, _, _, phys, _, kind, active = struct.unpack_from(
                "<IHBBHBBB", self.mem, _FMMU0 + 16 * i)
            if active & 1 and length and kind in (1, 2) and phys + length <= MEM_SIZE:
                self.fmmus.append((log, log + length, phys, kind))

    # -- process data -------------------------------------------------------------------------
    def logical(self, cmd: int, laddr: int, frame: bytearray, off: int, n: int) -> int:
        """Serve a logical datagram through the FMMUs; return the WKC increment."""
        state = self.mem[_AL_STATUS] & 0x0F
        if state < SAFE_OP:
            return 0
        end = laddr + n
        done = 0
        m = self.mem
        for lstart, lend, phys, kind in self.fmmus:
            if lstart >= end or lend <= laddr:
                continue
            a = lstart if lstart > laddr else laddr
            b = lend if lend < end else end
            if kind == 1:
                if cmd != LWR:
                    frame[off + a - laddr:off + b - laddr] = m[phys + a - lstart:phys + b - lstart]
                    done |= 1
            elif cmd != LRD and state == OP:
                m[phys + a - lstart:phys + b - lstart] = frame[off + a - laddr:off + b - laddr]
                self.last_output_s = self.now
                done |= 2
        return done if cmd == LRW else (1 if done else 0)

    def output_image(self) -> bytes | bytearray:
        """The outputs as they act on the world: the written image in OP, else the safe state."""
        if self.mem[_AL_STATUS] & 0x0F == OP:
            return self.mem[OUTPUT_SM_START:OUTPUT_SM_START + self.output_bytes]
        return self.safe_outputs

    def watchdog_deadline(self) -> float | None:
        """When the process-data watchdog runs out (monotonic s), None if it is not running."""
        if self._watchdog_on and self.mem[_AL_STATUS] & 0x0F == OP:
            return self.last_output_s + self.watchdog_s
        return None

    def check_watchdog(self, now: float) -> bool:
        """Apply the watchdog at time `now`; True if it ran out now."""
        deadline = self.watchdog_deadline()
        if deadline is None or now < deadline:
            return False
        self.fall(SAFE_OP, 0x001B)
        if 0x4061 in self.od.objects:  # an EL41x2 whose watchdog is disabled holds its outputs
            last = bytes(self.mem[OUTPUT_SM_START:OUTPUT_SM_START + self.output_bytes])
            self.safe_outputs = safe_outputs(self.od.value, len(self.outputs), last)
            self._held = True
        return True
