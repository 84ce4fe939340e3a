"""Campaign files (`configs/*.yaml`): rig, scenarios x levels x repetitions, chirp, control, limits.

Every section is validated at load time with unknown keys rejected and every problem reported at
once with file, line, key and value (`sim.schema.configfile`). Paths inside a campaign file (the
plant, the bus) are relative to the campaign file. The keys are documented in
`docs/campaign-files.md`.

`load_campaign` resolves a campaign once, at the edge: the file validated, its paths made
absolute, the plant and bus files it names loaded and validated. The `Campaign` it returns is what
every later step uses (the runs, the worker processes, which receive it pickled, the recorder,
`rig plan`): nothing reads the campaign's files again.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import yaml
from pydantic import Field, model_validator

from analysis.defaults import DEFAULT_BAND_HZ, DEFAULT_CONFIDENCE, DEFAULT_RESOLUTION_HZ
from rig.loop.limits import Limits
from rig.manifest import RESERVED
from rig.stimulus.control import ControlConfig
from rig.stimulus.excitation import ChirpConfig
from sim.schema.channels import DEFAULT_TABLE, INPUTS_SIM, Channel, validate_table
from sim.schema.configfile import (
    ConfigError,
    KeyProblems,
    StrictModel,
    located,
    parse_model,
    read_text,
)

__all__ = ["Campaign", "CampaignFile", "load_campaign"]

if TYPE_CHECKING:
    from sim.plant_config import PlantConfig

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class EmulatorSection(StrictModel):
    """The emulated segment `rig acquire` starts per run (ethercat only): `python -m sim.ethercat`
    bound to `plant` with the run's scenario and seed, on the emulator's end of a veth pair."""

    plant: str                      # plant YAML, relative to the campaign file
    interface: Annotated[str, Field(min_length=1, max_length=15)] = "ecs0"  # emulator's end
    # SCHED_FIFO (None: none); above the loop's 80 and its sinks' 70: the emulator plays the
    # hardware, which a master busy-polling for its reply must not starve
    realtime_priority: Annotated[int, Field(ge=1, le=99)] | None = 90


class RigSection(StrictModel):
    """Which backend drives the run: the simulated plant or the EtherCAT bus (with, optionally,
    the emulated segment started per run)."""

    backend: Literal["sim", "ethercat"] = "sim"
    plant: str | None = None        # sim: plant YAML, relative to the campaign file
    seed: Annotated[int, Field(ge=0)] = 0   # sim: base seed; each run derives its own from it
    bus: str | None = None          # ethercat: rig YAML (configs/rig/*.yaml)
    interface: str | None = None    # ethercat: the master's interface, instead of the bus file's
    emulator: EmulatorSection | None = None  # ethercat: start the emulated segment per run

    @model_validator(mode="after")
    def _backend_needs(self) -> RigSection:
        if self.backend == "sim" and self.plant is None:
            raise KeyProblems([(("plant",), "the sim backend needs a plant file", None)])
        if self.backend == "ethercat" and self.bus is None:
            raise KeyProblems([(("bus",), "the ethercat backend needs a bus file", None)])
        if self.backend == "sim" and self.interface is not None:
            raise KeyProblems([(("interface",), "only the ethercat backend has an interface",
                                self.interface)])
        if self.backend == "sim" and self.emulator is not None:
            raise KeyProblems([(("emulator",), "only the ethercat backend has an emulator (the "
                                "sim backend runs its plant in process)",
                                self.emulator.model_dump())])
        return self


class Scenario(StrictModel):
    """One structural condition; for the sim backend `name` is a scenario of the plant file."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")]
    instruction: str = ""           # what the operator does before it (real rig; --yes skips)
    damaged: bool | None = None     # the truth, where known (simulated campaigns): for analysis


class AnalysisSection(StrictModel):
    """Defaults for `rig analyze` on this campaign's data."""

    band_hz: tuple[NonNegative, Positive] = DEFAULT_BAND_HZ
    confidence: Annotated[float, Field(gt=0.5, lt=1)] = DEFAULT_CONFIDENCE
    resolution_hz: Positive = DEFAULT_RESOLUTION_HZ


class CampaignFile(StrictModel):
    """A campaign: scenarios x levels x repetitions of one constant-force chirp run each."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]+$")]
    description: str = ""
    rig: RigSection
    scenarios: list[Scenario] = Field(min_length=1)
    reference: str                  # the scenario damaged ones are compared against
    levels_n: list[Positive] = Field(min_length=1)   # force amplitudes Q0, N
    repetitions: Annotated[int, Field(ge=1)] = 1
    friction_force_n: Positive | None = None  # dry friction at the driven point, N (beta = F/Q0)
    chirp: ChirpConfig = ChirpConfig()
    control: ControlConfig = ControlConfig()
    limits: Limits
    ramp_s: NonNegative = 0.5       # ramp of the drive to 0 V at every end of a run, s
    settle_s: NonNegative = 1.0     # rest between runs, s (simulated in virtual time)
    output: str | None = None       # default out/<name>, relative to the working directory
    analysis: AnalysisSection = AnalysisSection()
    channels: list[Channel] | None = None  # the channel table (sim.schema.channels); None: the
    # load cell's force (the reference) and the encoder's displacement at the driven point

    @model_validator(mode="after")
    def _consistent(self) -> CampaignFile:
        names = [s.name for s in self.scenarios]
        problems = [(("scenarios", i, "name"), "duplicate scenario name", n)
                    for i, n in enumerate(names) if n in names[:i]]
        problems += [(("scenarios", i, "name"), _folder_problem(n, "scenario"), n)
                     for i, n in enumerate(names) if _folder_problem(n, "scenario")]
        if _folder_problem(self.name, "campaign"):
            problems.append((("name",), _folder_problem(self.name, "campaign"), self.name))
        if self.reference not in names:
            problems.append((("reference",), f"expected one of the scenarios {names}",
                             self.reference))
        if len(set(self.levels_n)) != len(self.levels_n):
            problems.append((("levels_n",), "levels must be distinct", self.levels_n))
        if self.channels is not None:
            problems += [(("channels", *key), message, value)
                         for key, message, value in validate_table(self.channels)]
        if problems:
            raise KeyProblems(problems)
        return self


def _folder_problem(name: str, what: str) -> str:
    """Why `name` cannot name the folder of a campaign (`out/<name>`) or of a scenario
    (`runs/<name>/`, `feedforward/<name>/`): "" if it can. The pattern of the key already keeps
    out "/", NUL and the empty name."""
    if name in (".", ".."):
        where = "the folder itself" if name == "." else "the parent folder"
        return f"'{name}' is {where} in a path, not a {what}'s own folder; choose another name"
    if what == "scenario" and name in RESERVED:
        return (f"reserved: the campaign folder's layout uses {', '.join(sorted(RESERVED))}; "
                "choose another name")
    return ""


class Campaign:
    """A campaign resolved once: the validated file (`spec`), its text as run, and the plant and
    bus files it names, loaded (`plant`: the sim backend's; `bus`: the ethercat backend's;
    `emulator_plant`: the emulated segment's), with their absolute paths (`plant_path`, ...)."""

    def __init__(self, path: Path, spec: CampaignFile, text: str) -> None:
        from sim.plant_config import load_plant
        from sim.schema.bus import BusConfig, load_bus

        self.path = path
        self.spec = spec
        self.text = text
        rig = spec.rig
        self.plant_path = self._absolute(rig.plant)
        self.bus_path = self._absolute(rig.bus)
        self.emulator_plant_path = self._absolute(rig.emulator.plant if rig.emulator else None)
        self.plant: PlantConfig | None = load_plant(self.plant_path) if self.plant_path else None
        self.bus: BusConfig | None = load_bus(self.bus_path) if self.bus_path else None
        self.emulator_plant: PlantConfig | None = (load_plant(self.emulator_plant_path)
                                                   if self.emulator_plant_path else None)

    @property
    def channels(self) -> tuple[Channel, ...]:
        """The channel table: the file's, else `DEFAULT_TABLE`; a node `driven` is the plant's
        driven mass (sim)."""
        table = tuple(self.spec.channels) if self.spec.channels is not None else DEFAULT_TABLE
        driven = (self.plant.structure.masses[self.plant.driven].name
                  if self.plant is not None else None)
        if driven is None:
            return table
        return tuple(c.model_copy(update={"node": driven}) if c.node == "driven" else c
                     for c in table)

    def _absolute(self, relative: str | None) -> Path | None:
        return None if relative is None else self.resolve(relative).resolve()

    def resolve(self, relative: str) -> Path:
        """A path of the campaign file, relative to the file's folder."""
        p = Path(relative)
        return p if p.is_absolute() else (self.path.parent / p)

    @property
    def output(self) -> Path:
        """The campaign folder (`output`, or out/<name>)."""
        return Path(self.spec.output) if self.spec.output else Path("out") / self.spec.name

    def resolved_yaml(self) -> str:
        """The campaign as run: every default filled in, paths absolute (kept in each run file)."""
        data = self.spec.model_dump(mode="json")
        for section, key, _ in _rig_paths(data["rig"]):
            section[key] = str(self.resolve(section[key]).resolve())
        return yaml.safe_dump(data, sort_keys=False)


def _rig_paths(rig: dict) -> list[tuple[dict, str, str]]:
    """(mapping, key, dotted key) of every path set in a dumped rig section."""
    out = [(rig, k, f"rig.{k}") for k in ("plant", "bus") if rig[k] is not None]
    if rig["emulator"] is not None:
        out.append((rig["emulator"], "plant", "rig.emulator.plant"))
    return out


def load_campaign(path: str | Path) -> Campaign:
    """Load and validate a campaign file; `ConfigError` names file, line, key and value."""
    path = Path(path)
    text = read_text(path)
    spec = parse_model(text, CampaignFile, source=str(path))
    for section, key, dotted in _rig_paths(spec.rig.model_dump()):
        value = section[key]
        full = Path(value) if Path(value).is_absolute() else path.parent / value
        if not full.is_file():
            raise ConfigError(str(path), [f"{path}: {dotted}: no such file {full} "
                                          f"(got {value!r})"])
    campaign = Campaign(path, spec, text)
    problems = _channel_problems(campaign)
    if problems:
        raise located(text, str(path), problems)
    return campaign


def _channel_problems(campaign: Campaign) -> list[tuple[tuple[str | int, ...], str, object]]:
    """The channel table against the rig: on the simulated rig each input is one it has and each
    node a mass or a detachable member of its plant; the ethercat backend reads the bus file's
    force and displacement only (yet)."""
    if campaign.spec.channels is None:
        return []
    problems: list[tuple[tuple[str | int, ...], str, object]] = []
    plant = campaign.plant
    nodes = _plant_nodes(plant) if plant is not None else set()
    driven = plant.structure.masses[plant.driven].name if plant is not None else "driven"
    for i, c in enumerate(campaign.spec.channels):
        if plant is not None:
            if c.input not in INPUTS_SIM:
                problems.append((("channels", i, "input"), f"expected one of the simulated "
                                 f"rig's inputs {list(INPUTS_SIM)}", c.input))
            if c.input == "model" and c.quantity not in ("displacement", "velocity",
                                                         "acceleration"):
                problems.append((("channels", i, "quantity"), "a simulated sensor (input: model) "
                                 "measures displacement, velocity or acceleration", c.quantity))
            if c.node != "driven" and c.node not in nodes:
                problems.append((("channels", i, "node"), f"expected a node of the plant "
                                 f"{plant.name!r} ({', '.join(sorted(nodes))}, or driven)", c.node))
            if c.input in ("load_cell", "encoder") and c.node not in ("driven", driven):
                problems.append((("channels", i, "node"), f"the {c.input} is at the driven mass "
                                 f"{driven!r}", c.node))
        elif campaign.bus is not None:
            problems += _bus_channel_problems(campaign, i, c)
    return problems


def _bus_channel_problems(campaign: Campaign, i: int,
                          c: Channel) -> list[tuple[tuple[str | int, ...], str, object]]:
    """A channel on the ethercat backend: its input the bus file's force (`load_cell`),
    displacement (`encoder`) or one of its `signals.inputs`, in the channel's SI unit; with the
    emulated segment, a node of its plant and a quantity the emulator can measure."""
    bus, where = campaign.bus, ("channels", i)
    assert bus is not None
    if c.input in ("load_cell", "encoder"):
        return []
    if c.input not in bus.signals.inputs:
        return [((*where, "input"), f"expected load_cell, encoder or an input of the bus file "
                 f"{campaign.bus_path} ({', '.join(sorted(bus.signals.inputs)) or 'it has none'})",
                 c.input)]
    problems: list[tuple[tuple[str | int, ...], str, object]] = []
    unit = bus.signals.inputs[c.input].unit
    if unit != c.si_unit:
        problems.append(((*where, "input"), f"the bus input {c.input!r} is in {unit}, the "
                         f"channel's {c.quantity} in {c.si_unit}", c.input))
    plant = campaign.emulator_plant
    if plant is not None:
        nodes = _plant_nodes(plant)
        if c.node not in nodes:
            problems.append(((*where, "node"), f"expected a node of the emulated plant "
                             f"{plant.name!r} ({', '.join(sorted(nodes))})", c.node))
        if c.quantity not in ("displacement", "velocity", "acceleration"):
            problems.append(((*where, "quantity"), "the emulator measures displacement, "
                             "velocity or acceleration", c.quantity))
    return problems


def _plant_nodes(plant: PlantConfig) -> set[str]:
    """Where a simulated sensor can sit: the structure's masses and every scenario's detachable
    members."""
    nodes = {m.name for m in plant.structure.masses}
    for scenario in plant.damage.values():
        nodes |= {d.name for d in scenario.detach}
    return nodes
