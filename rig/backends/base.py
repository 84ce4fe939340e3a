"""The backend protocol: `open() -> BackendInfo`, `exchange(drive_v) -> Sample`, `close()`.

Implemented by the in-process simulated rig (`rig.backends.sim`) and the EtherCAT master
(`rig.backends.ethercat`) alike and chosen by the campaign's `rig.backend` field. `exchange` is
called once per cycle from the loop thread: it writes the drive, reads the inputs and returns
them in SI units. It must not allocate per call beyond Python floats: it fills and returns the same
`Sample` object every cycle (copy the fields out if you keep them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

__all__ = ["Backend", "BackendError", "BackendInfo", "BusStats", "CountsBus", "Sample"]


class BackendError(RuntimeError):
    """The hardware (or its stand-in) failed in a way that must end the run."""


@dataclass(slots=True)
class Sample:
    """One cycle's inputs in SI units; `ok` is False for a cycle whose inputs are not fresh or not
    valid (a lost frame, a working-counter error, a status bit of a sensor's terminal set): the
    values are then the last good ones, and `why` says what (a text made before the run)."""

    force_n: float = 0.0
    displacement_m: float = 0.0
    responses: list[float] = field(default_factory=list)
    """The other channels' values (SI), in the order of the run's `ch_<name>` columns; the list
    is made once per run and refilled."""
    ok: bool = True
    bad_cycles: int = 0  # consecutive bad cycles so far (0 when ok)
    why: str = ""        # of the last bad cycle


@dataclass(frozen=True)
class BackendInfo:
    """Identity of what the run talks to, recorded with the run."""

    kind: str                     # "sim" | "ethercat"
    cycle_s: float                # the cycle period the backend expects, s
    description: str              # human-readable identity (plant and seed, or the slaves found)
    details: dict[str, str] = field(default_factory=dict)
    drive_limit_v: float = 10.0   # the DAC's range: |drive| is saturated to this, V


@dataclass
class BusStats:
    """What the bus did in this run: cycles exchanged, frames lost, working-counter errors, late
    replies, AL state reads beside the cycle (counts). The run file's stop record keeps each field
    as `bus_<field>` (docs/hdf5-format.md)."""

    cycles: int = 0
    lost_frames: int = 0
    wkc_errors: int = 0
    late_replies: int = 0  # good replies that took longer than receive_timeout_us
    state_checks: int = 0
    status_errors: int = 0  # cycles with a declared status bit set (data invalid, overrange, ...)


@runtime_checkable
class CountsBus(Protocol):
    """A backend that counts what its bus did (the EtherCAT master); the loop records `stats`
    after `close` into the run's stop record."""

    stats: BusStats


class Backend(Protocol):
    """What the cyclic loop needs from the rig."""

    def open(self) -> BackendInfo:
        """Bring the rig up; outputs at their safe state (0 V)."""
        ...

    def exchange(self, drive_v: float) -> Sample:
        """Write the drive command (V), advance one cycle, return that cycle's inputs (SI)."""
        ...

    def close(self) -> None:
        """Outputs to their safe state, release the hardware. Safe to call twice."""
        ...
