"""`python -m sim.ethercat`: emulate a rig bus file's slaves on a network interface (root).

    python -m sim.ethercat --iface ecs0 --bus configs/rig/reference.yaml \
        [--plant configs/plant/pantograph.yaml --scenario safe --seed 0] \
        [--slaves EK1100,EL3356,EL4132] [--fault lose:probability=0.001 ...] [--events FILE] \
        [--realtime 50] [--parent PID] [--encoder-counts N] [--channels JSON]

Without `--plant` a static linear stand-in (`LinearPlant`) is bound. `--channels JSON`: a
campaign's channels whose `input` names one of the bus file's `signals.inputs` (a channel table,
`sim.schema.channels.table_json`): each such input carries that channel's measurement of the
plant (`sim.channel_sensors`; `rig acquire` passes it). `--encoder-counts N`: the
encoder reads N counts with the plant at rest (an EL5101 keeps its count from earlier runs).
`--slaves` emulates another line than the file's (names from the terminal catalogue) to show a
master refusing it. Events are JSON lines on stdout (or FILE). SIGTERM or SIGINT stops it; so does
the end of process PID, its parent, with `--parent` (Linux `PR_SET_PDEATHSIG`: the process that
started it, e.g. `rig acquire`, leaves no emulator behind even if it is killed). Exit 0, or 2 for
bad input.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from sim.ethercat.binding import (
    BindingError,
    LinearPlant,
    OffsetPlant,
    ProcessBinding,
    SteppedPlant,
)
from sim.ethercat.esc import SlaveController
from sim.ethercat.faults import FaultError, FaultInjector, parse_fault
from sim.ethercat.segment import Segment
from sim.ethercat.server import Events, serve
from sim.ethercat.terminals import CATALOGUE, Terminal, TerminalError, terminal_for
from sim.schema.bus import BusConfig, load_bus
from sim.schema.channels import table_from_json
from sim.schema.configfile import ConfigError
from sim.schema.lifetime import end_with_parent


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sim.ethercat", description=__doc__.split("\n")[0])
    p.add_argument("--iface", required=True, help="interface to serve (the emulator's veth end)")
    p.add_argument("--bus", required=True, type=Path, help="rig bus file (configs/rig/*.yaml)")
    p.add_argument("--plant", type=Path, help="plant file (configs/plant/*.yaml)")
    p.add_argument("--scenario", default="safe", help="plant scenario (default: safe)")
    p.add_argument("--seed", type=int, default=0, help="plant and fault seed (default: 0)")
    p.add_argument("--slaves", help="comma-separated terminal names to emulate instead of the "
                   "bus file's slaves")
    p.add_argument("--fault", action="append", default=[], help="KIND:key=value,... (repeatable)")
    p.add_argument("--realtime", type=int, metavar="PRIORITY", help="run with SCHED_FIFO at "
                   "this priority (1-99, root)")
    p.add_argument("--parent", type=int, metavar="PID", help="stop when process PID, this "
                   "one's parent, ends")
    p.add_argument("--encoder-counts", type=int, default=0, metavar="N", help="the encoder's "
                   "count with the plant at rest (default 0)")
    p.add_argument("--channels", help="JSON channel table (sim.schema.channels.table_json): "
                   "what the bus file's other inputs measure (each channel's input names one), "
                   "needs --plant")
    p.add_argument("--events", type=Path, help="write the JSON-lines events here (default: "
                   "stdout)")
    return p


def _terminals(config: BusConfig, names: str | None) -> list[Terminal]:
    if names is None:
        return [terminal_for(s.vendor_id, s.product_code, s.revision) for s in config.slaves]
    by_name = {t.name: t for t in CATALOGUE}
    out = []
    for name in (n.strip() for n in names.split(",")):
        if name not in by_name:
            raise TerminalError(f"--slaves: expected names among {sorted(by_name)}, got {name!r}")
        out.append(by_name[name])
    return out


def _plant(args: argparse.Namespace, config: BusConfig
           ) -> tuple[SteppedPlant, Callable[[], list[float]] | None, list[str]]:
    """The plant, and with --channels the reading of the other inputs and their keys."""
    if args.plant is None:
        if args.channels:
            raise ValueError("--channels: needs --plant (the linear stand-in has no nodes)")
        return LinearPlant(), None, []
    from sim.channel_sensors import ModelSensors
    from sim.plant import Plant, load_plant

    plant_config = load_plant(args.plant)
    if abs(plant_config.cycle_s - config.cycle_s) > 1e-12:
        raise ValueError(f"--plant cycle_s: expected the bus file's {config.cycle_s:g} s, got "
                         f"{plant_config.cycle_s:g} s")
    plant = Plant(plant_config, args.scenario, args.seed)
    plant.prepare()  # every matrix now: a cache miss in a cycle would cost several ms
    if not args.channels:
        return plant, None, []
    channels = table_from_json(args.channels)
    unknown = [c.input for c in channels if c.input not in config.signals.inputs]
    if unknown:
        raise ValueError(f"--channels: inputs {unknown} are not among the bus file's inputs "
                         f"{sorted(config.signals.inputs)}")
    sensors = ModelSensors(channels, plant, plant_config, args.seed)
    return plant, sensors.read, [c.input for c in channels]


def main(argv: list[str] | None = None) -> int:
    """Run the emulator until SIGTERM/SIGINT; return the exit code."""
    args = _parser().parse_args(argv)
    stream = sys.stdout if args.events is None else args.events.open("w", encoding="utf-8")
    events = Events(stream)
    try:
        config = load_bus(args.bus)
        slaves = [SlaveController(t, i, listener=events.state_listener)
                  for i, t in enumerate(_terminals(config, args.slaves))]
        segment = Segment(slaves)
        plant, read_inputs, inputs = _plant(args, config)
        if args.encoder_counts:
            plant = OffsetPlant(plant, args.encoder_counts * config.signals.displacement.scale)
        binding = ProcessBinding(config, slaves, plant, inputs, read_inputs)
        faults = FaultInjector([parse_fault(f) for f in args.fault], segment, seed=args.seed)
    except (ConfigError, TerminalError, BindingError, FaultError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if binding.unbound:
        events.emit("unbound", signals=binding.unbound)
    if args.realtime is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime))
        except (OSError, ValueError) as exc:
            print(f"error: --realtime {args.realtime}: {exc}", file=sys.stderr)
            return 2
    stop = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.append(True))
    if args.parent is not None:
        try:
            end_with_parent(args.parent)
        except (OSError, ValueError) as exc:
            print(f"error: --parent {args.parent}: {exc}", file=sys.stderr)
            return 2
    try:
        serve(args.iface, segment, binding, faults, events, lambda: bool(stop))
    except OSError as exc:
        print(f"error: --iface {args.iface}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
