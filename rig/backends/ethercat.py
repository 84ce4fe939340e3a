"""The EtherCAT backend: SOEM through pysoem, configured by a rig bus file
(`rig.backends.bus_check`).

Bring-up (`open`): open the interface (SOEM's one raw socket made non-blocking,
`rig.backends.soem_socket`; a second, redundant port is refused), `config_init`, compare the slaves
found with the expected ones (a `BusMismatch` lists expected against found; the bus is set back to
INIT, nothing driven), each slave's CoE `startup` writes in its PRE-OP -> SAFE-OP hook (pysoem's
`config_func`, which `config_map` calls before it reads the slave's PDO mapping from CoE), each
object read back (a refused write or a read-back that differs refuses the bus naming the slave, the
object and the SDO abort code's text: nothing driven), `config_map`, the `record` objects read into
the run's start record (`details["coe"]`), check the signals fit the images, the DAC's safe state
read from the terminal (`rig.backends.coe.dac_safe_state`: refused unless it is 0 V of drive with
the watchdog on), the bus file's fixed `outputs` placed by object, SAFE_OP, process-data
watchdog set on every slave with outputs, outputs at their safe state, one priming exchange. OP is
requested on the first `exchange` (the loop's priming exchange), so the watchdog starts only once
the loop cycles.

Per cycle (`exchange`): the drive is encoded (saturated to the DAC's range) into the DAC's output
image before the frame is sent; `receive_processdata` waits at most `receive_timeout_us` (below
the period); the working counter is compared with the expected one; inputs are decoded with the
calibration, the encoder's counter unwrapped. With the socket non-blocking SOEM polls until the
timeout: a reply later than `receive_timeout_us` is a lost frame, and a lost frame costs the
timeout (blocking, as SOEM leaves it, `recv` slept a kernel tick, 4-11 ms measured at HZ 250).
`stats.late_replies` counts replies taken although the exchange took longer than the timeout
(the master descheduled during it). A lost frame or a working-counter error gives
`ok=False` with the last good values and the count of consecutive bad cycles; more than
`max_bad_cycles` in a row raise `BackendError`. The AL states are read beside the cycle - every
`state_check_cycles` cycles and on a working-counter error - and a slave out of OP raises
`BackendError` with its AL status code (a slave that does not answer: a cable pull).

`close`: outputs to their safe state, sent, bus to INIT, interface closed; safe to call twice.
"""

from __future__ import annotations

import socket
import struct
import time
from collections.abc import Sequence

from rig.backends import coe
from rig.backends.base import BackendError, BackendInfo, BusStats, Sample
from rig.backends.bus_check import FoundSlave, compare_slaves
from rig.backends.soem_socket import new_ethercat_sockets, set_nonblocking
from sim.schema.bus import (
    BusConfig,
    CoeWrite,
    Offsets,
    SignalSpec,
    StatusBit,
    fixed_outputs,
    pdo_offsets,
)
from sim.schema.ethercat import INIT, OP, state_text

__all__ = ["BusMismatch", "BusStats", "EthercatBackend", "scan"]

_NO_FRAME = -1
_STATE_TIMEOUT_US = 2_000_000
_OP_TRIES = 500
_OP_POLL_US = 2000
_SOEM_RET_US = 2000  # pysoem's default `ret` (its soem_config.c)
_WHY_LOST = "no frame returned"
_SET_COUNTER_FRAMES = 100  # frames the encoder has to acknowledge (or drop) a set counter
_PROBE_TIMEOUT_US = 2000  # a slave's AL status read beside the cycle; at least receive_timeout_us
_SM_REFUSED = (0x001D, 0x001E)  # AL status codes of a sync manager unlike the PDOs (ETG.1000.6)
_RECHECK_BAD = 5  # while bad cycles go on, read the states again every this many cycles


_IDENTITY_ATTEMPTS = 3
"""Bus reads at bring-up before an unreadable slave name counts as a mismatch."""

class BusMismatch(BackendError):
    """The bus is not the configured one; `problems` has one line per differing slave."""

    def __init__(self, interface: str, problems: list[str]) -> None:
        self.problems = problems
        super().__init__(f"EtherCAT on {interface}: the bus does not match the configuration:\n"
                         + "\n".join(f"  {p}" for p in problems))


class _ImageMismatch(BackendError):
    """A bring-up a lost frame spoiled: SOEM sized a process image otherwise than the slave's CoE
    mapping (`coe.image_mismatch`), or a slave refused SAFE_OP for its sync managers (AL status
    0x001D, 0x001E: SOEM does not check its writes of SM2/SM3): the bring-up is made again."""


class _Signal:
    """A signal resolved on the bus: the pysoem slave, the spec, its `struct` format and its
    byte offset in the slave's image."""

    def __init__(self, spec: SignalSpec, slave: object, offset: int) -> None:
        self.spec = spec
        self.slave = slave
        self.fmt = struct.Struct(spec.format)
        self.offset = offset


def _set_watchdog(slave: object, ms: float, timeout_us: int) -> None:
    """The process-data watchdog (ESC register 0x0420, in units of the watchdog divider 0x0400:
    (divider + 2) x 40 ns) set to `ms`, each register access waiting up to `timeout_us` (pysoem's
    `set_watchdog` waits 2-4 ms, which a loaded host can miss) and made again after a lost frame
    (`coe.ATTEMPTS` in all; then `BackendError` naming the slave)."""
    divider = int.from_bytes(_register(slave, "_fprd", 0x0400, 2, timeout_us), "little")
    ticks = round(ms * 1e6 / ((divider + 2) * 40))
    if not 0 < ticks <= 0xFFFF:
        raise BackendError(f"watchdog_ms: {ms:g} ms is {ticks} watchdog ticks of "
                           f"{(divider + 2) * 40} ns; expected 1 to 65535")
    _register(slave, "_fpwr", 0x0420, ticks.to_bytes(2, "little"), timeout_us)


def _register(slave: object, access: str, address: int, arg: object, timeout_us: int) -> bytes:
    """One register read (`_fprd`, `arg` bytes) or write (`_fpwr`, `arg` the data) of `slave`,
    made again when its frame is lost (the working counter stays 0)."""
    import pysoem

    for _ in range(coe.ATTEMPTS):
        try:
            return getattr(slave, access)(address, arg, timeout_us) or b""
        except pysoem.WkcError:
            continue
    raise BackendError(f"slave {slave.name}: no answer to register 0x{address:04X} "  # type: ignore
                       f"({coe.ATTEMPTS} frames lost, {timeout_us} us each)")


def _found(master: object) -> list[FoundSlave]:
    return [FoundSlave(i + 1, s.name, s.man, s.id, s.rev, s.state)
            for i, s in enumerate(master.slaves)]  # type: ignore[attr-defined]


def _frame_timeouts(receive_timeout_us: int) -> None:
    """SOEM's own wait for a frame outside the cycle (pysoem's process-wide
    `settings.timeouts.ret`, 2 ms by default: register reads and writes at bring-up and beside
    the cycle, resent every `ret` until their own timeout) made at least the bus file's
    `receive_timeout_us`: a reply later than that counts as lost everywhere, not only in the cycle
    (a bring-up read once lost its 2 ms on a loaded test host, with the test segment's 200 ms
    receive timeout). The scan's broadcast read keeps SOEM's `safe` wait (20 ms)."""
    import pysoem

    pysoem.settings.timeouts.ret = max(_SOEM_RET_US, receive_timeout_us)


def _open_master(interface: str) -> object:
    """A pysoem master opened on `interface`, its one socket non-blocking (`rig.backends.
    soem_socket`: SOEM's receive wait then ends at its timeout, not at the next kernel tick)."""
    import pysoem

    master = pysoem.Master()
    try:
        opened = new_ethercat_sockets(lambda: master.open(interface))
    except ConnectionError as exc:
        raise BackendError(f"EtherCAT: cannot open interface {interface!r}: {exc}") from None
    index = socket.if_nametoindex(interface)
    if [i for _, i in opened.values()] != [index]:
        master.close()
        raise BackendError(f"EtherCAT on {interface}: expected SOEM to open one EtherCAT socket, "
                           f"on interface index {index}; found (descriptor: (inode, interface "
                           f"index)) {opened} (a redundant second port is not supported)")
    set_nonblocking(next(iter(opened)))
    return master


def _read_bus(master: object, expected: Sequence[str] | None = None) -> list[FoundSlave]:
    """`config_init` (the slaves to PRE_OP), read again, up to `_IDENTITY_ATTEMPTS` times, until
    the slaves read are the `expected` names or two reads agree: SOEM counts the slaves with one
    broadcast read that it resends for 20 ms (no reply -> no slave), and reads each name from its
    EEPROM 8 bytes at a time with a short timeout (a read timed out -> the name cut or empty: on
    a stalled host "EL3356-0010" came back as "EL3356-001"), so a mismatch is reported only once
    read twice alike. A bus still empty after the last attempt gives []."""
    found: list[FoundSlave] = []
    previous: list[tuple] | None = None
    for _ in range(_IDENTITY_ATTEMPTS):
        n = master.config_init()
        found = _found(master) if n > 0 else []
        if not (found and all(f.name for f in found)):
            continue
        names = [f.name for f in found]
        identity = [(f.position, f.name, f.vendor_id, f.product_code, f.revision) for f in found]
        if (expected is not None and names == list(expected)) or identity == previous:
            break
        previous = identity
    return found


def scan(interface: str) -> list[FoundSlave]:
    """The slaves on `interface` (`config_init` only: PRE_OP, nothing mapped), then INIT."""
    master = _open_master(interface)
    try:
        found = _read_bus(master)
        if found:
            master.read_state()
            found = _found(master)  # with the states just read
        master.state = INIT
        master.write_state()
        return found
    finally:
        master.close()


class EthercatBackend:
    """The rig on EtherCAT as the bus file `config` describes it (`interface` overrides the
    file's, e.g. for a test's veth pair); `responses`: the bus inputs (`signals.inputs` keys) of
    the run's other channels, in the order of their `Sample.responses`."""

    def __init__(self, config: BusConfig, *, interface: str | None = None,
                 responses: Sequence[str] = ()) -> None:
        self.config = config
        self.interface = interface or config.interface
        self.responses = tuple(responses)
        unknown = [r for r in self.responses if r not in config.signals.inputs]
        if unknown:
            raise BackendError(f"responses: expected inputs of the bus file "
                               f"{sorted(config.signals.inputs)}, got {unknown}")
        self.stats = BusStats()
        self._master: object | None = None
        self._in_op = False
        self._sample = Sample()
        self._bad = 0

    # -- bring-up -----------------------------------------------------------------------------
    def open(self) -> BackendInfo:
        """Bring the bus to SAFE_OP with outputs safe and one exchange done; see the module."""

        if self._master is not None:
            raise BackendError("EtherCAT backend: already open")
        _frame_timeouts(self.config.receive_timeout_us)
        for attempt in range(coe.ATTEMPTS):
            master = _open_master(self.interface)
            self._master = master
            try:
                return self._bring_up(master)
            except _ImageMismatch as exc:  # SOEM lost a mailbox reply: bring it up again
                self._shutdown(send_safe=False)
                if attempt == coe.ATTEMPTS - 1:
                    raise BackendError(f"EtherCAT on {self.interface}: bring-up failed "
                                       f"{coe.ATTEMPTS} times: {exc}") from None
            except BaseException as exc:
                self._shutdown(send_safe=False)
                if type(exc).__module__.startswith("pysoem"):  # a frame SOEM lost, named
                    raise BackendError(f"EtherCAT on {self.interface}: bring-up failed: "
                                       f"{type(exc).__name__} {exc}".rstrip()) from exc
                raise
        raise AssertionError("unreachable")

    def _bring_up(self, master: object) -> BackendInfo:
        import pysoem

        cfg = self.config
        found = _read_bus(master, [s.name for s in cfg.slaves])
        problems = compare_slaves(cfg.slaves, found)
        if problems:
            raise BusMismatch(self.interface, problems)
        slaves = master.slaves
        for position, spec in enumerate(cfg.slaves):
            if spec.startup:
                slaves[position].config_func = coe.startup_hook(self.interface,
                                                                slaves[position], position, spec)
        io_bytes = master.config_map()
        recorded = coe.record(self.interface, slaves, cfg.slaves)
        self._mappings: dict[tuple[int, bool], coe.Entries] = {}
        self._force, self._disp, self._drive = (
            self._signal(slaves, key, output=key == "drive")
            for key in ("force", "displacement", "drive"))
        self._inputs = [self._signal(slaves, key, output=False) for key in self.responses]
        coe_slaves = {i for i, _ in self._mappings} | {
            i for i, spec in enumerate(cfg.slaves) if spec.startup or spec.record or spec.outputs}
        mismatch = coe.image_mismatch(slaves, coe_slaves,
                                      lambda i, output: self._entries(slaves, i, output))
        if mismatch:
            raise _ImageMismatch(mismatch)
        dac = cfg.slave_index(cfg.signals.drive.slave)
        safe_state = coe.dac_safe_state(self.interface, slaves[dac], dac, cfg.slaves[dac],
                                        cfg.signals.drive)
        self._fixed = self._fixed_outputs(slaves)
        if master.state_check(pysoem.SAFEOP_STATE, _STATE_TIMEOUT_US) != pysoem.SAFEOP_STATE:
            states = self._states()
            if any(code in _SM_REFUSED for _, code in states):
                raise _ImageMismatch("did not reach SAFE_OP: "
                                     + "; ".join(line for line, _ in states))
            self._raise_states("did not reach SAFE_OP")
        for s in slaves:
            if len(s.output):
                _set_watchdog(s, cfg.watchdog_ms, max(_SOEM_RET_US, cfg.receive_timeout_us))
        self._out = bytearray(self._fixed.get(dac, bytes(len(self._drive.slave.output))))
        self._status = self._status_bits(slaves)
        self._why_wkc = f"working counter below the expected {master.expected_wkc}"
        self._safe_count = cfg.signals.drive.count(0.0)
        self._write_safe_outputs(master)
        self._expected_wkc = master.expected_wkc
        self._timeout_s = cfg.receive_timeout_us * 1e-6
        self._counter_span = None
        if cfg.signals.displacement.counter:
            lo, hi = cfg.signals.displacement.type_range()
            self._counter_span = hi - lo + 1
            self._unsigned = lo == 0
        self._raw_counter: int | None = None
        self._counter = 0
        self._last = (0.0, 0.0)
        self._values = [0.0] * len(self._inputs)  # the responses' last good values (SI)
        master.send_processdata()
        if master.receive_processdata(_STATE_TIMEOUT_US) == self._expected_wkc:
            self._decode(self._force.slave.input)
        self._sample.force_n, self._sample.displacement_m = self._last
        self._sample.responses = self._values
        identity = "; ".join(f"{f.position}: {f.identity()}" for f in found)
        return BackendInfo(
            kind="ethercat", cycle_s=cfg.cycle_s,
            description=f"EtherCAT on {self.interface}: " + ", ".join(f.name for f in found),
            details={"interface": self.interface, "slaves": identity,
                     "expected_wkc": str(self._expected_wkc), "io_map_bytes": str(io_bytes),
                     "watchdog_ms": f"{cfg.watchdog_ms:g}",
                     "receive_timeout_us": str(cfg.receive_timeout_us), "coe": recorded,
                     "dac_safe_state": safe_state},
            drive_limit_v=cfg.drive_limit_v())

    def _entries(self, slaves: list, index: int, output: bool) -> coe.Entries:
        """The PDO mapping of slave `index` (0-based) over CoE, read once per bring-up."""
        key = (index, output)
        if key not in self._mappings:
            try:
                self._mappings[key] = coe.read_entries(slaves[index], output)
            except BackendError as exc:
                raise BackendError(f"EtherCAT on {self.interface}: slave {index + 1}: "
                                   f"{exc}") from None
        return self._mappings[key]

    def _mapping(self, slaves: list, index: int, output: bool) -> Offsets:
        """Where each object sits in slave `index`'s image (`_entries`)."""
        return pdo_offsets(self._entries(slaves, index, output))

    def _signal(self, slaves: list, key: str, *, output: bool) -> _Signal:
        """Signal `key` placed in its slave's image: by its object in the mapping read over CoE,
        or at its byte offset (BackendError naming the key if it is not there)."""
        spec = self.config.signals.spec(key)
        index = self.config.slave_index(spec.slave)
        slave = slaves[index]
        size = len(slave.output if output else slave.input)
        key = key if key in ("force", "displacement", "drive") else f"inputs.{key}"
        mapping = self._mapping(slaves, index, output) if spec.object is not None else None
        try:
            offset = spec.place(key, mapping, size, f"the {'output' if output else 'input'} "
                                                    f"image of slave {index + 1}")
        except ValueError as exc:
            raise BackendError(f"EtherCAT on {self.interface}: {exc}") from None
        return _Signal(spec, slave, offset)

    def _status_bits(self, slaves: list) -> list[tuple[object, list[tuple[int, int, str]]]]:
        """The declared status bits of the force and displacement signals, by slave, each with
        its `why` text (made now: the cycle only compares)."""
        cfg = self.config
        out: dict[int, list[tuple[int, int, str]]] = {}
        for key in ("force", "displacement", *self.responses):
            spec = cfg.signals.spec(key)
            index = cfg.slave_index(spec.slave)
            size = len(slaves[index].input)
            for bit in spec.status:
                name = key if key in ("force", "displacement") else f"inputs.{key}"
                where = f"signals.{name}.status {bit.name!r}"
                mapping = (self._mapping(slaves, index, False) if bit.object is not None
                           else None)
                try:
                    byte, shift = bit.place(mapping, where)
                except ValueError as exc:
                    raise BackendError(f"EtherCAT on {self.interface}: {exc}") from None
                if byte >= size:
                    raise BackendError(f"{where}: expected a byte below {size} (the input image "
                                       f"of slave {index + 1}), got {byte}")
                out.setdefault(index, []).append(
                    (byte, 1 << shift,
                     f"slave {index + 1} ({cfg.slaves[index].name}) status: {bit.name}"))
        return [(slaves[i], bits) for i, bits in out.items()]

    def _fixed_outputs(self, slaves: list) -> dict[int, bytes]:
        """Each slave's output image with the bus file's fixed `outputs` in place (slaves with
        none are not listed: all zero)."""
        out = {}
        for index, spec in enumerate(self.config.slaves):
            if spec.outputs:
                try:
                    out[index] = fixed_outputs(spec.outputs, self._mapping(slaves, index, True),
                                               len(slaves[index].output),
                                               f"slaves[{index}].outputs")
                except ValueError as exc:
                    raise BackendError(f"EtherCAT on {self.interface}: {exc}") from None
        return out

    def _write_safe_outputs(self, master: object) -> None:
        """Every slave's outputs zero but the fixed ones, the drive at its safe count."""
        for index, s in enumerate(master.slaves):  # type: ignore[attr-defined]
            s.output = self._fixed.get(index, bytes(len(s.output)))
        self._encode(self._safe_count)

    def _encode(self, count: int) -> None:
        d = self._drive
        d.fmt.pack_into(self._out, d.offset, count)
        d.slave.output = bytes(self._out)

    def _go_op(self) -> None:
        import pysoem

        m = self._master
        m.state = pysoem.OP_STATE  # type: ignore[union-attr]
        m.write_state()  # type: ignore[union-attr]
        for _ in range(_OP_TRIES):
            m.send_processdata()  # type: ignore[union-attr]
            m.receive_processdata(self.config.receive_timeout_us)  # type: ignore[union-attr]
            if m.state_check(pysoem.OP_STATE, _OP_POLL_US) == pysoem.OP_STATE:  # type: ignore
                self._in_op = True
                if self._disp.spec.set_counter is not None:
                    self._set_counter()
                return
        self._raise_states("did not reach OP")

    def _set_counter(self) -> None:
        """The bus file's `set_counter`, in OP before the first cycle: the request bit raised
        with the count until the encoder's done bit is set, then dropped until it clears
        (`BackendError` naming the bit after `_SET_COUNTER_FRAMES` frames); the counter is then
        taken afresh (its first count: the one set)."""
        m, d, cfg = self._master, self._disp, self.config
        spec = d.spec.set_counter
        assert m is not None and spec is not None
        index = cfg.slave_index(d.spec.slave)
        where = f"signals.displacement.set_counter of slave {index + 1} ({cfg.slaves[index].name})"
        size = len(d.slave.output)  # type: ignore[attr-defined]
        base = self._fixed.get(index, bytes(size))
        try:
            raised = fixed_outputs([CoeWrite(object=spec.request, type="u8", value=1),
                                    CoeWrite(object=spec.value, type="u32", value=spec.count)],
                                   self._mapping(m.slaves, index, True), size, where)  # type: ignore
            byte, bit = StatusBit(name="set counter done", object=spec.done).place(
                self._mapping(m.slaves, index, False), where)  # type: ignore[attr-defined]
        except ValueError as exc:
            raise BackendError(f"EtherCAT on {self.interface}: {exc}") from None
        for image, done in ((bytes(a | b for a, b in zip(base, raised, strict=True)), 1),
                            (base, 0)):
            d.slave.output = image  # type: ignore[attr-defined]
            for _ in range(_SET_COUNTER_FRAMES):
                m.send_processdata()  # type: ignore[attr-defined]
                m.receive_processdata(cfg.receive_timeout_us)  # type: ignore[attr-defined]
                if d.slave.input[byte] >> bit & 1 == done:  # type: ignore[attr-defined]
                    break
            else:
                raise BackendError(f"EtherCAT on {self.interface}: {where}: {spec.done} not "
                                   f"{done} after {_SET_COUNTER_FRAMES} frames")
        self._raw_counter = None

    # -- the cycle ----------------------------------------------------------------------------
    def exchange(self, drive_v: float) -> Sample:
        """Write the drive (V, saturated), exchange one frame, return that cycle's inputs (SI)."""
        m = self._master
        if m is None:
            raise BackendError("EtherCAT backend: exchange before open")
        if not self._in_op:
            self._go_op()
        self._encode(self._drive.spec.count(drive_v))
        t0 = time.perf_counter()
        m.send_processdata()  # type: ignore[attr-defined]
        wkc = m.receive_processdata(self.config.receive_timeout_us)  # type: ignore[attr-defined]
        st = self.stats
        st.cycles += 1
        sample = self._sample
        why = ""
        if wkc == self._expected_wkc:
            if time.perf_counter() - t0 > self._timeout_s:
                st.late_replies += 1
            image = self._force.slave.input  # type: ignore[attr-defined]  # one copy a cycle
            why = self._status_set(image)
            if not why:
                self._decode(image)
                sample.force_n, sample.displacement_m = self._last
                sample.ok = True
                sample.bad_cycles = self._bad = 0
            else:
                st.status_errors += 1
        elif wkc == _NO_FRAME:
            st.lost_frames += 1
            why = _WHY_LOST
        else:
            st.wkc_errors += 1
            why = self._why_wkc
            if self._bad == 0 or (self._bad + 1) % _RECHECK_BAD == 0:
                self._check_states(f"working counter {wkc}, expected {self._expected_wkc}")
        if why:
            self._bad += 1
            sample.ok, sample.bad_cycles, sample.why = False, self._bad, why
            if self._bad > self.config.max_bad_cycles:
                raise BackendError(f"EtherCAT on {self.interface}: {self._bad} consecutive bad "
                                   f"cycles (max_bad_cycles = {self.config.max_bad_cycles}); "
                                   f"last: {why}")
        if st.cycles % self.config.state_check_cycles == 0:
            self._check_states("periodic check")
        return sample

    def _status_set(self, force_image: bytes) -> str:
        """The `why` of the first declared status bit set in this cycle's inputs, else ""
        (`force_image`: the load cell's slave's inputs, read once this cycle)."""
        force_slave = self._force.slave
        for slave, bits in self._status:
            image = force_image if slave is force_slave else slave.input  # type: ignore
            for byte, mask, why in bits:
                if image[byte] & mask:
                    return why
        return ""

    def _decode(self, force_image: bytes) -> None:
        """Force and displacement (SI) from this cycle's inputs (`force_image`: the load cell's
        slave's, already read), the counter unwrapped."""
        f, d = self._force, self._disp
        force = f.spec.value(f.fmt.unpack_from(force_image, f.offset)[0])
        d_image = force_image if d.slave is f.slave else d.slave.input  # type: ignore
        raw = d.fmt.unpack_from(d_image, d.offset)[0]
        span = self._counter_span
        if span is None:
            count = raw
        elif self._raw_counter is None:  # the first: its representative nearest 0 (an unsigned
            # counter kept from earlier runs at -9 counts reads 65527: it is -9, not 3.3 m)
            count = self._counter = raw - span if raw >= span // 2 and self._unsigned else raw
        else:
            step = (raw - self._raw_counter) % span
            self._counter += step - span if step >= span // 2 else step
            count = self._counter
        self._raw_counter = raw
        self._last = (force, d.spec.value(count))
        values = self._values
        for j, e in enumerate(self._inputs):
            image = force_image if e.slave is f.slave else e.slave.input  # type: ignore
            values[j] = e.spec.value(e.fmt.unpack_from(image, e.offset)[0])

    # -- AL states beside the cycle -----------------------------------------------------------
    def _check_states(self, why: str) -> None:
        """Read the AL states; raise `BackendError` naming every slave out of OP or silent."""
        m = self._master
        self.stats.state_checks += 1
        all_op = m.read_state() == OP and all(s.state == OP for s in m.slaves)  # type: ignore
        if all_op and why == "periodic check":
            return
        problems = self._probe_all()
        if problems:
            raise BackendError(f"EtherCAT on {self.interface}: {why}: " + "; ".join(problems))

    def _probe_all(self) -> list[str]:
        """One line per slave that is not in OP (with its AL status code) or does not answer."""
        return [line for line, _ in self._states()]

    def _states(self) -> list[tuple[str, int | None]]:
        """(line, AL status code) per slave not in OP, (line, None) per slave that does not
        answer."""
        import pysoem

        problems: list[tuple[str, int | None]] = []
        timeout_us = max(_PROBE_TIMEOUT_US, self.config.receive_timeout_us)
        for i, s in enumerate(self._master.slaves):  # type: ignore[union-attr]
            try:
                raw = s._fprd(0x0130, 6, timeout_us)
            except pysoem.WkcError:
                problems.append((f"slave {i + 1} ({s.name}) does not answer (cable pulled or "
                                 "slave lost)", None))
                continue
            status, code = raw[0], raw[4] | raw[5] << 8
            if status != OP:
                problems.append((f"slave {i + 1} ({s.name}) left OP: {state_text(status)}, AL "
                                 f"status code 0x{code:04X} "
                                 f"({pysoem.al_status_code_to_string(code)})", code))
        return problems

    def _raise_states(self, what: str) -> None:
        problems = self._probe_all()
        raise BackendError(f"EtherCAT on {self.interface}: {what}: "
                           + ("; ".join(problems) or "every slave answers in OP"))

    # -- shutdown -----------------------------------------------------------------------------
    def close(self) -> None:
        """Outputs to their safe state and sent, bus to INIT, interface closed (idempotent)."""
        self._shutdown(send_safe=True)

    def _shutdown(self, *, send_safe: bool) -> None:
        m = self._master
        if m is None:
            return
        self._master = None
        try:
            if send_safe and hasattr(self, "_out"):
                self._write_safe_outputs(m)
                for _ in range(3):
                    m.send_processdata()  # type: ignore[attr-defined]
                    m.receive_processdata(self.config.receive_timeout_us)  # type: ignore
            m.state = INIT  # type: ignore[attr-defined]
            m.write_state()  # type: ignore[attr-defined]
        finally:
            self._in_op = False
            m.close()  # type: ignore[attr-defined]
