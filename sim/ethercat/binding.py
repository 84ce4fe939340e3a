"""Process data <-> plant: the emulated terminals' images bound to a plant stepped once per frame.

Per process-data frame, after the reply has been sent: the drive (V) is decoded from the DAC's
output image as it acts on the world (the written counts in OP, the safe state otherwise), the plant
advances one cycle with it held, and the measured force (N) and displacement (m) go into the
inputs: an EL3356 measures the force as its own settings say (`sim.ethercat.load_cell`: filter,
update, weight calculation, status), any other input and the encoder with the rig file's
calibration inverted (saturated to the entry's range, the encoder counter wrapping and set by its
"set counter": `sim.ethercat.encoder`), and the other inputs (`signals.inputs`) with what the
campaign's channels measure there (`sim.channel_sensors`, each value through its entry's
calibration inverted, as the encoder). The next
frame reads them: the inputs a frame returns were latched before its outputs act, as on a real
bus, so the samples lag the in-process backend's by one cycle (force and displacement alike: the
FRF is unchanged).
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from typing import Protocol

from sim.ethercat.encoder import SetCounter
from sim.ethercat.esc import SlaveController
from sim.ethercat.load_cell import LoadCell
from sim.ethercat.sii import INPUT_SM_START
from sim.ethercat.terminals import LOAD_CELL_CAPACITY_N, LOAD_CELL_RATED_MV_V, el3356_weight
from sim.schema.bus import BusConfig, Offsets, SignalSpec, parse_object, pdo_offsets

__all__ = ["BindingError", "LinearPlant", "OffsetPlant", "ProcessBinding", "SteppedPlant",
           "load_cell_for"]


class BindingError(ValueError):
    """A signal that does not fit the emulated slave's process image."""


class SteppedPlant(Protocol):
    """What the emulator needs from a plant (`sim.plant.Plant` is one)."""

    def step(self, drive_v: float) -> tuple[float, float]:
        """One cycle with `drive_v` (V) held -> measured (force N, displacement m)."""
        ...

    def reset(self) -> None:
        """Back to rest, time 0."""
        ...


class LinearPlant:
    """A static linear stand-in for `sim.plant.Plant`: force = `gain_n_per_v` x the drive of the
    cycle, displacement = `compliance_m_per_n` x force (for tests and demos of the bus alone)."""

    def __init__(self, gain_n_per_v: float = 2.0, compliance_m_per_n: float = 1e-3) -> None:
        self.gain_n_per_v = gain_n_per_v
        self.compliance_m_per_n = compliance_m_per_n

    def step(self, drive_v: float) -> tuple[float, float]:
        """Measured (force N, displacement m) at the end of a cycle with `drive_v` held."""
        force = self.gain_n_per_v * drive_v
        return force, self.compliance_m_per_n * force

    def reset(self) -> None:
        """Stateless: nothing to reset."""


class OffsetPlant:
    """`plant` whose measured displacement starts `offset_m` away from 0: an encoder that keeps
    its count from earlier runs, as the EL5101 does (its counter is not reset at power-up of the
    bus, only by "set counter" or a reference mark)."""

    def __init__(self, plant: SteppedPlant, offset_m: float) -> None:
        self.plant, self.offset_m = plant, offset_m

    def step(self, drive_v: float) -> tuple[float, float]:
        """The plant's step, its displacement shifted by `offset_m` (m)."""
        force, displacement = self.plant.step(drive_v)
        return force, displacement + self.offset_m

    def reset(self) -> None:
        """The plant's reset (the offset stays)."""
        self.plant.reset()


class _Entry:
    """A resolved signal: its slave, address in that slave's memory (None while the slave's PDO
    assignment does not map its object), format and calibration. A signal named by object is
    placed again whenever the slave's CoE settings change (a PDO assignment in PRE-OP)."""

    def __init__(self, key: str, spec: SignalSpec, slave: SlaveController, output: bool) -> None:
        self.key, self.spec, self.slave, self.output = key, spec, slave, output
        self.fmt = struct.Struct(spec.format)
        self.count = spec.count  # SI value -> the entry's count
        self.address: int | None = None
        if spec.object is None:
            self.place(strict=True)
            return
        offered = {(e.index, e.subindex) for p in slave.terminal.pdos for e in p.entries}
        if parse_object(spec.object) not in offered:
            raise BindingError(f"signals.{key}: {spec.object} is in no PDO of the "
                               f"{slave.terminal.name} at position {slave.position + 1}")
        self.place(strict=False)  # unbound until the master assigns a PDO that maps it
        slave.od.listeners.append(lambda *_: self.place(strict=False))

    def place(self, *, strict: bool) -> None:
        """Find the entry in the slave's current image (BindingError if `strict` and it is not
        there; else it is left unbound until it is)."""
        s = self.slave
        pdos, size = (s.outputs, s.output_bytes) if self.output else (s.inputs, s.input_bytes)
        offsets = pdo_offsets([(e.index, e.subindex, e.bits) for p in pdos for e in p.entries])
        try:
            byte = self.spec.place(self.key, offsets, size, f"the {s.terminal.name} image at "
                                                            f"position {s.position + 1}")
        except ValueError as exc:
            if strict:
                raise BindingError(str(exc)) from None
            self.address = None
            return
        self.address = byte if self.output else INPUT_SM_START + byte


def _find(config: BusConfig, key: str, slaves: list[SlaveController]
          ) -> SlaveController | None:
    """The emulated slave carrying signal `key`: the configured position if the emulated line
    has the configured slave there, else the first emulated slave of that name, else None."""
    index = config.slave_index(config.signals.spec(key).slave)
    name = config.slaves[index].name
    if index < len(slaves) and slaves[index].terminal.name == name:
        return slaves[index]
    return next((s for s in slaves if s.terminal.name == name), None)


def _offsets(slave: SlaveController) -> Callable[[], tuple[Offsets, Offsets]]:
    """() -> (inputs, outputs): where `slave`'s assigned PDOs put each object now."""

    def offsets() -> tuple[Offsets, Offsets]:
        return tuple(pdo_offsets([(e.index, e.subindex, e.bits) for p in pdos for e in p.entries])
                     for pdos in (slave.inputs, slave.outputs))  # type: ignore[return-value]

    return offsets


def load_cell_for(slave: SlaveController, cycle_s: float) -> LoadCell:
    """The measurement chain of the EL3356 `slave` (`sim.ethercat.load_cell`), placed in its
    images wherever the PDO assignment puts its objects."""
    return LoadCell(slave.od, cycle_s, slave.terminal.load_cell_update_s or 0.0,
                    capacity_n=LOAD_CELL_CAPACITY_N, rated_mv_v=LOAD_CELL_RATED_MV_V,
                    weight=el3356_weight, offsets=_offsets(slave))


def _set_counter_for(entry: _Entry) -> SetCounter | None:
    """The set-counter handshake of an EL5101 carrying a counter signal (else None)."""
    if not (entry.spec.counter and entry.slave.terminal.name.startswith("EL5101")):
        return None
    lo, hi = entry.spec.type_range()
    handshake = SetCounter(hi - lo + 1, _offsets(entry.slave))
    entry.slave.od.listeners.append(handshake.place)
    return handshake


class ProcessBinding:
    """Binds `config.signals` to the emulated `slaves` and steps `plant` once per frame.

    The emulated line may differ from the configured one (to show a master refusing it): a signal
    whose slave is not emulated stays unbound (its input reads 0; an unbound drive is 0 V), and
    `unbound` names it.
    """

    def __init__(self, config: BusConfig, slaves: list[SlaveController],
                 plant: SteppedPlant, inputs: Sequence[str] = (),
                 read_inputs: Callable[[], Sequence[float]] | None = None) -> None:
        sig = config.signals
        self.unbound: list[str] = []
        entries: dict[str, _Entry | None] = {}
        for key in ("force", "displacement", "drive"):
            slave = _find(config, key, slaves)
            spec = getattr(sig, key)
            if slave is None:
                self.unbound.append(key)
                entries[key] = None
            else:
                entries[key] = _Entry(key, spec, slave, output=key == "drive")
        self._force, self._disp, self._drive = (entries["force"], entries["displacement"],
                                                entries["drive"])
        force_slave = None if self._force is None else self._force.slave
        self._cell = (load_cell_for(force_slave, config.cycle_s) if force_slave is not None
                      and force_slave.terminal.load_cell_update_s is not None else None)
        self._set_counter = None if self._disp is None else _set_counter_for(self._disp)
        self._inputs: list[_Entry | None] = []
        for key in inputs:  # the other inputs: what `read_inputs` measures, in its order
            slave = _find(config, key, slaves)
            if slave is None:
                self.unbound.append(f"inputs.{key}")
            self._inputs.append(None if slave is None else
                                _Entry(f"inputs.{key}", sig.inputs[key], slave, output=False))
        self._read_inputs = read_inputs
        self.plant = plant
        self.steps = 0
        self.drive_v = 0.0

    def current_drive_v(self) -> float:
        """The drive the DAC puts out now, V (its safe state unless it is in OP)."""
        e = self._drive
        if e is None or e.address is None:
            return 0.0
        return e.spec.value(e.fmt.unpack_from(e.slave.output_image(), e.address)[0])

    def step(self) -> None:
        """Advance the plant one cycle with the current drive; latch its measurements."""
        self.drive_v = drive = self.current_drive_v()
        force, displacement = self.plant.step(drive)
        cell = self._cell
        if cell is not None:  # the EL3356 measures as its settings say, not as the bus file
            s = self._force.slave  # type: ignore[union-attr]
            cell.step(force, s.mem, INPUT_SM_START, s.output_image())
        if cell is None and (e := self._force) is not None and e.address is not None:
            e.fmt.pack_into(e.slave.mem, e.address, e.count(force))
        if (e := self._disp) is not None and e.address is not None:
            count, handshake = e.count(displacement), self._set_counter
            if handshake is not None:  # the EL5101's counter, as "set counter" left it
                count = handshake.count(count, e.slave.mem, INPUT_SM_START,
                                        e.slave.output_image())
                count -= handshake.span if count > e.spec.type_range()[1] else 0
            e.fmt.pack_into(e.slave.mem, e.address, count)
        if self._read_inputs is not None:
            for e, value in zip(self._inputs, self._read_inputs(), strict=True):
                if e is not None and e.address is not None:
                    e.fmt.pack_into(e.slave.mem, e.address, e.count(value))
        self.steps += 1
