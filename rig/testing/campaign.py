"""A small recorded campaign without the simulated rig: a linear SDOF plant behind the real loop.

For tests, benchmarks and dry runs of `rig analyze`: `record_campaign` writes run files through
`rig.loop.cycle.run_once`, `rig.stimulus.excitation.Excitation` and `rig.recorder.Recorder` into
the folder layout of `rig.manifest` (runs/<scenario>/L<i>-<Q0>N/rep<r>.h5) with the metadata keys of
`rig.campaign` and a resolved YAML holding `analysis`, `reference`, `friction_force_n`.

`SdofBackend`: force F = gain x drive (held over the cycle, zero-order hold), m x'' + c x' + k x = F
integrated exactly over each cycle; the inputs returned are F and x at the end of the cycle, plus
Gaussian sensor noise (seeded). Its FRF is x / F = 1 / (k - m w^2 + j c w) (`analytic_frf`) times
exp(+j w T / 2) to first order in the cycle T: a row's displacement is the end of the cycle over
which its force was held, half a cycle after the force's midpoint.

Every file is a run file of format version 2 with its channel table in `/start/channels`: by
default `DEFAULT_TABLE` (the force and the driven point's displacement). A scenario's `responses`
(`FakeResponse`) add response channels, each at its own node: an SDOF of its own (mass, stiffness,
damping) driven by the same held force, its displacement, velocity or acceleration at the end of
each cycle (exactly, the same zero-order hold as the driven point) plus its own Gaussian noise,
in the column `ch_<name>` (SI). They are computed after the run from its `drive_v` column (the
force held is gain x drive), so the loop records exactly what it records without them; every
scenario of a campaign must name the same responses (one channel table), a damaged scenario
changes the plant of some of them (`analytic_response`: each one's transfer function).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import h5py
import numpy as np
import yaml
from numpy.typing import NDArray
from scipy.linalg import expm

from analysis.defaults import DEFAULT_BAND_HZ, DEFAULT_CONFIDENCE
from rig.backends.base import BackendInfo, Sample
from rig.loop.cycle import RunResult, run_once
from rig.loop.limits import Limits
from rig.manifest import CampaignFolder, PlannedRun, plan_runs
from rig.recorder import Recorder
from rig.stimulus.control import ControlConfig
from rig.stimulus.excitation import ChirpConfig, Excitation
from sim.schema.channels import DEFAULT_TABLE, Channel, column, table_json
from sim.schema.runfile import CHANNELS, SAMPLES, RunMetadata

__all__ = ["FakeResponse", "FakeScenario", "SdofBackend", "analytic_frf", "analytic_response",
           "channel_table", "record_campaign"]

_DERIVATIVE = {"displacement": 0, "velocity": 1, "acceleration": 2}


@dataclass(frozen=True)
class FakeResponse:
    """A response channel at `node`: an SDOF of mass (kg), stiffness (N/m) and damping (N s/m)
    driven by the rig's force, measured as `quantity` (displacement, velocity or acceleration)
    along `direction`, with Gaussian noise of RMS `noise` in SI (m, m/s, m/s^2)."""

    name: str
    node: str
    quantity: str = "displacement"
    direction: str = "+Z"
    mass_kg: float = 10.0
    stiffness_n_per_m: float = 4.0e3
    damping_n_s_per_m: float = 20.0
    noise: float = 2e-6

    def scaled(self, stiffness: float = 1.0) -> FakeResponse:
        """The same channel with its stiffness times `stiffness` (a damage at its node)."""
        return replace(self, stiffness_n_per_m=stiffness * self.stiffness_n_per_m)

    @property
    def channel(self) -> Channel:
        """Its row of the channel table (SI unit, simulated sensor)."""
        unit = {"displacement": "m", "velocity": "m/s", "acceleration": "m/s^2"}[self.quantity]
        return Channel(name=self.name, quantity=self.quantity, unit=unit,  # type: ignore[arg-type]
                       node=self.node, direction=self.direction, input="model", noise=self.noise)


@dataclass(frozen=True)
class FakeScenario:
    """A structural condition of the SDOF plant: mass (kg), stiffness (N/m), damping (N s/m)."""

    name: str
    mass_kg: float = 10.0
    stiffness_n_per_m: float = 4.0e3
    damping_n_s_per_m: float = 20.0
    damaged: bool | None = None
    responses: tuple[FakeResponse, ...] = ()


def analytic_frf(scenario: FakeScenario, f_hz: NDArray[np.float64]) -> NDArray[np.complex128]:
    """x / F of the continuous SDOF plant, m/N."""
    w = 2.0 * np.pi * np.asarray(f_hz, dtype=float)
    return 1.0 / (scenario.stiffness_n_per_m - scenario.mass_kg * w**2
                  + 1j * scenario.damping_n_s_per_m * w)


def analytic_response(response: FakeResponse,
                      f_hz: NDArray[np.float64]) -> NDArray[np.complex128]:
    """The continuous transfer function of a response channel: (j w)^p / (k - m w^2 + j c w) in
    its SI unit per N, p = 0, 1, 2 for displacement, velocity, acceleration."""
    w = 2.0 * np.pi * np.asarray(f_hz, dtype=float)
    return (1j * w) ** _DERIVATIVE[response.quantity] / (
        response.stiffness_n_per_m - response.mass_kg * w**2 + 1j * response.damping_n_s_per_m * w)


def channel_table(scenarios: Sequence[FakeScenario]) -> tuple[Channel, ...]:
    """The campaign's channel table: `DEFAULT_TABLE` and the scenarios' responses, which every
    scenario must name alike (ValueError naming the scenario otherwise)."""
    names = [tuple(r.channel for r in s.responses) for s in scenarios]
    for s, table in zip(scenarios, names, strict=True):
        if table != names[0]:
            raise ValueError(f"scenarios[{s.name!r}].responses: expected the channels of "
                             f"{scenarios[0].name!r} ({[c.name for c in names[0]]}), got "
                             f"{[c.name for c in table]}")
    return DEFAULT_TABLE + (names[0] if names else ())


def _response_values(response: FakeResponse, force_n: NDArray[np.float64], cycle_s: float,
                     rng: np.random.Generator) -> NDArray[np.float64]:
    """The channel's values at the end of each cycle under the held `force_n`, plus its noise."""
    m, k, c = response.mass_kg, response.stiffness_n_per_m, response.damping_n_s_per_m
    a = np.array([[0.0, 1.0, 0.0], [-k / m, -c / m, 1.0 / m], [0.0, 0.0, 0.0]])
    phi = expm(a * cycle_s)[:2]  # (x, v) at the cycle's end from (x, v, F) at its start
    state, out = np.zeros(2), np.empty(len(force_n))
    p = _DERIVATIVE[response.quantity]
    for i, force in enumerate(force_n):
        state = phi[:, :2] @ state + phi[:, 2] * force
        out[i] = state[p] if p < 2 else (force - c * state[1] - k * state[0]) / m
    return out + response.noise * rng.standard_normal(len(force_n))


def _add_channels(path: Path, scenario: FakeScenario, table: tuple[Channel, ...], seed: int,
                  gain_n_per_v: float, cycle_s: float) -> None:
    """Write the channel table into the closed run file (over the default one the recorder
    wrote: the fake backend measures force and displacement only) and a column per simulated
    response."""
    with h5py.File(path, "r+") as f:
        if CHANNELS in f:
            del f[CHANNELS]
        f.create_dataset(CHANNELS, data=table_json(table), dtype=h5py.string_dtype())
        if not scenario.responses:
            return
        old = f[SAMPLES]
        attrs = {k: list(old.attrs[k]) for k in ("columns", "units", "descriptions", "dtypes")}
        samples = old[()]
        drive = samples[:, attrs["columns"].index("drive_v")]
        force = gain_n_per_v * np.clip(drive, -10.0, 10.0)
        extra = [_response_values(r, force, cycle_s, np.random.default_rng([seed, i]))
                 for i, r in enumerate(scenario.responses)]
        for r in scenario.responses:
            attrs["columns"].append(column(r.channel))
            attrs["units"].append(r.channel.si_unit)
            attrs["descriptions"].append(f"{r.quantity} at node {r.node} {r.direction} "
                                         f"(simulated sensor)")
            attrs["dtypes"].append("float64")
        del f[SAMPLES]
        new = f.create_dataset(SAMPLES, data=np.column_stack([samples, *extra]),
                               maxshape=(None, samples.shape[1] + len(extra)))
        for key, values in attrs.items():
            new.attrs[key] = values


class SdofBackend:
    """The SDOF plant of the module docstring behind the backend protocol (no allocation per call
    beyond floats; the noise is drawn in blocks)."""

    def __init__(self, scenario: FakeScenario, *, seed: int, cycle_s: float = 2e-3,
                 gain_n_per_v: float = 10.0, force_noise_n: float = 5e-3,
                 displacement_noise_m: float = 2e-6) -> None:
        self.scenario = scenario
        self.seed = seed
        self.cycle_s = cycle_s
        self.gain_n_per_v = gain_n_per_v
        self.noise = (force_noise_n, displacement_noise_m)
        m, k, c = scenario.mass_kg, scenario.stiffness_n_per_m, scenario.damping_n_s_per_m
        a = np.array([[0.0, 1.0, 0.0], [-k / m, -c / m, 1.0 / m], [0.0, 0.0, 0.0]])
        phi = expm(a * cycle_s)  # augmented state (x, v, F): exact zero-order hold of F
        self._phi = tuple(float(v) for v in phi[:2].ravel())
        self._sample = Sample()
        self._rng = np.random.default_rng(seed)
        self._block: list[float] = []
        self._x = self._v = 0.0

    def open(self) -> BackendInfo:
        """At rest, outputs at 0 V."""
        self._x = self._v = 0.0
        return BackendInfo(kind="fake", cycle_s=self.cycle_s,
                           description=f"SDOF fake '{self.scenario.name}', seed {self.seed}",
                           details={"scenario": self.scenario.name, "seed": str(self.seed)})

    def exchange(self, drive_v: float) -> Sample:
        """Hold F = gain x drive over one cycle; return F and x (with noise) at its end."""
        force = self.gain_n_per_v * max(-10.0, min(10.0, drive_v))
        p = self._phi
        x, v = self._x, self._v
        self._x = p[0] * x + p[1] * v + p[2] * force
        self._v = p[3] * x + p[4] * v + p[5] * force
        if len(self._block) < 2:
            self._block = self._rng.standard_normal(8192).tolist()
        s = self._sample
        s.force_n = force + self.noise[0] * self._block.pop()
        s.displacement_m = self._x + self.noise[1] * self._block.pop()
        return s

    def close(self) -> None:
        """Nothing to release."""


LIMITS = Limits(max_force_n=200.0, max_displacement_m=0.5, max_drive_v=10.0,
                max_drive_slew_v_per_s=1e4)


def campaign_yaml(name: str, scenarios: Sequence[FakeScenario], levels_n: Sequence[float],
                  repetitions: int, reference: str, friction_force_n: float | None,
                  chirp: ChirpConfig, analysis: Mapping[str, object]) -> str:
    """The resolved campaign YAML kept in each run file (the keys `rig analyze` reads)."""
    return yaml.safe_dump({
        "name": name, "rig": {"backend": "fake"},
        "scenarios": [{"name": s.name, "damaged": s.damaged} for s in scenarios],
        "reference": reference, "levels_n": [float(q) for q in levels_n],
        "repetitions": repetitions, "friction_force_n": friction_force_n,
        "chirp": chirp.model_dump(), "analysis": dict(analysis)}, sort_keys=False)


def record_campaign(root: str | Path, scenarios: Sequence[FakeScenario],
                    levels_n: Sequence[float], repetitions: int, *, reference: str = "safe",
                    name: str = "fake", friction_force_n: float | None = None,
                    chirp: ChirpConfig | None = None, cycle_s: float = 2e-3,
                    analysis: Mapping[str, object] | None = None,
                    noise: tuple[float, float] = (5e-3, 2e-6), identity: str | None = None,
                    manifest: bool = False) -> dict[str, RunResult]:
    """Record scenarios x levels x repetitions into the campaign folder `root`; run_id -> result.

    chirp: default 0-10 Hz in 20 s with 1 s fades; analysis: the campaign's `analysis` section
    (default band 1-7 Hz, confidence z = 3, resolution 0.5 Hz for these short runs); identity:
    the campaign identity in each run's metadata (default `NAME:fake`); manifest: also write the
    folder's manifest with that identity, as `rig acquire` does.
    """
    chirp = chirp or ChirpConfig(f_start_hz=0.0, f_stop_hz=10.0, duration_s=20.0, fade_in_s=1.0,
                                 fade_out_s=1.0)
    analysis = analysis or {"band_hz": list(DEFAULT_BAND_HZ), "confidence": DEFAULT_CONFIDENCE,
                            "resolution_hz": 0.5}
    text = campaign_yaml(name, scenarios, levels_n, repetitions, reference, friction_force_n,
                         chirp, analysis)
    table = channel_table(scenarios)
    folder = CampaignFolder(root, identity or f"{name}:fake", lambda _: True)
    by_name = {s.name: s for s in scenarios}
    results = {}
    plan = plan_runs(list(by_name), levels_n, repetitions)
    for i, run in enumerate(plan):
        results[run.run_id] = _record(folder, run, by_name[run.scenario], i, name, text, chirp,
                                      cycle_s, friction_force_n, noise, table)
    if manifest:
        folder.write_manifest(plan)
    return results


def _record(folder: CampaignFolder, run: PlannedRun, scenario: FakeScenario, seed: int,
            name: str, text: str, chirp: ChirpConfig, cycle_s: float,
            friction_force_n: float | None, noise: tuple[float, float],
            table: tuple[Channel, ...]) -> RunResult:
    path = folder.run_path(run)
    path.parent.mkdir(parents=True, exist_ok=True)
    control = ControlConfig(initial_drive_v_per_n=0.1)
    backend = SdofBackend(scenario, seed=seed, cycle_s=cycle_s, force_noise_n=noise[0],
                          displacement_noise_m=noise[1])
    metadata = RunMetadata(
        campaign=name, run_id=run.run_id, scenario=run.scenario, level_index=run.level_index,
        level_n=run.level_n, repetition=run.repetition, seed=seed,
        friction_force_n=friction_force_n if friction_force_n is not None else float("nan"),
        damaged="unknown" if scenario.damaged is None else "true" if scenario.damaged
        else "false", campaign_identity=folder.identity)
    recorder = Recorder(path, config_yaml=text, metadata=metadata.to_attrs())
    result = run_once(backend, Excitation(chirp, control, run.level_n, cycle_s), recorder,
                      limits=LIMITS, realtime=False, ramp_s=0.05)
    _add_channels(path, scenario, table, seed, backend.gain_n_per_v, cycle_s)
    return result
