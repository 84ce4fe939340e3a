"""`rig plan`'s prediction: the error and detection per scenario and level from the plant model.

Before any run, for a campaign on the simulated rig: for each scenario and level, `seeds` open-loop
runs of the campaign's plant in direct mode (the force Q0 sin(phi) on the driven mass at once: the
force the rig's loop holds, without the loop), over the campaign's chirp, with every sensor, the
ambient force and the friction scatter on, on seeds of their own (not the campaign's runs). Their
Welch FRFs are combined and tested as `rig analyze` does (`analysis.damage`: magnitude spread per
frequency, the campaign's band, resolution, confidence and friction force). The prediction is that
of a campaign with `seeds` repetitions: fewer than the campaign's make sigma_S and the mean
difference noisier (eps is then biased up where the damage does little).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from analysis.damage import Detection, combine_repetitions, detect, z_threshold
from analysis.frf import FrfEstimate, frf_with_coherence
from rig.config import Campaign
from rig.stimulus.excitation import ChirpConfig
from sim.plant import Plant
from sim.plant_config import PlantConfig
from sim.schema.executor import Executor, LocalExecutor, Progress

__all__ = ["PlanError", "PlanResult", "chirp_force", "open_loop_frf", "predict"]

SEED_OFFSET = 10**9   # plan seeds: SEED_OFFSET + base seed * 10^6 + scenario * 10^4 + level * 100
MAX_SEEDS = 100       # + repetition, so that no two runs of a plan share a seed


class PlanError(ValueError):
    """A campaign `rig plan` cannot predict; the message names the key, expected vs actual."""


@dataclass(frozen=True)
class PlanResult:
    """Predicted z-tests (one per damaged scenario and level), the threshold z and the seeds."""

    detections: list[Detection]
    threshold: float
    seeds: int


def chirp_force(level_n: float, chirp: ChirpConfig, cycle_s: float) -> NDArray[np.float64]:
    """Force target per cycle (N): Q0 sin(phi), phi = 2 pi (f0 t + r t^2 / 2), with raised-cosine
    fades over `fade_in_s` from the start and `fade_out_s` after the sweep (as
    `rig.stimulus.excitation`)."""
    t = np.arange(round((chirp.duration_s + chirp.fade_out_s) / cycle_s)) * cycle_s
    rate = (chirp.f_stop_hz - chirp.f_start_hz) / chirp.duration_s
    phase = 2 * np.pi * (chirp.f_start_hz * t + rate * t**2 / 2)
    envelope = np.ones_like(t)
    if chirp.fade_in_s > 0:
        envelope *= 0.5 - 0.5 * np.cos(np.pi * np.clip(t / chirp.fade_in_s, 0, 1))
    if chirp.fade_out_s > 0:
        envelope *= 0.5 + 0.5 * np.cos(np.pi * np.clip((t - chirp.duration_s)
                                                        / chirp.fade_out_s, 0, 1))
    return level_n * envelope * np.sin(phase)


def open_loop_frf(config: PlantConfig, scenario: str, level_n: float, seed: int,
                  chirp: ChirpConfig, band_hz: tuple[float, float], resolution_hz: float
                  ) -> FrfEstimate:
    """One open-loop direct-mode chirp run of the plant -> its Welch FRF (m/N) over band_hz."""
    config = config.model_copy(update={"exciter": config.exciter.model_copy(
        update={"mode": "direct"})})
    plant = Plant(config, scenario, seed)
    gain_n_per_v = config.exciter.amplifier.force_gain_n_per_v
    drive_v = chirp_force(level_n, chirp, plant.cycle_s) / gain_n_per_v
    force, x = np.empty(drive_v.size), np.empty(drive_v.size)
    for k, u in enumerate(drive_v.tolist()):
        force[k], x[k] = plant.step(u)
    return frf_with_coherence(force, x, 1.0 / plant.cycle_s, band_hz=band_hz,
                              resolution_hz=resolution_hz)


def _run(*job: object) -> tuple[str, float, str, FrfEstimate]:
    scenario, level_n, seed = job[1], job[2], job[3]
    return scenario, level_n, f"{scenario}/{level_n:g}N/seed{seed}", open_loop_frf(*job)


def predict(campaign: Campaign, *, seeds: int = 3, workers: int | None = None,
            executor: Executor | None = None, progress: Progress | None = None) -> PlanResult:
    """The predicted Eq. (28) test of every damaged scenario against the reference, per level,
    its runs on `executor` (default `workers` local processes, one per core); the same for any
    executor (each run's seed is its own, results are taken in run order)."""
    spec = campaign.spec
    if spec.rig.backend != "sim" or spec.rig.plant is None:
        raise PlanError(f"rig.backend: expected 'sim' with a plant file for a prediction, got "
                        f"{spec.rig.backend!r}")
    if not 2 <= seeds <= MAX_SEEDS:
        raise PlanError(f"seeds: expected 2 to {MAX_SEEDS} (a spread needs two runs), got "
                        f"{seeds}")
    band = tuple(spec.analysis.band_hz)
    resolution = spec.analysis.resolution_hz
    names = [s.name for s in spec.scenarios]
    jobs = [(campaign.plant, name, float(q), SEED_OFFSET + spec.rig.seed * 10**6 + si * 10**4
             + li * 100 + r, spec.chirp, band, resolution)
            for si, name in enumerate(names) for li, q in enumerate(spec.levels_n)
            for r in range(seeds)]
    runs = (executor or LocalExecutor(workers or os.cpu_count() or 1)).map(_run, jobs, progress)
    by: dict[tuple[str, float], dict[str, FrfEstimate]] = {}
    for scenario, level_n, label, estimate in runs:
        by.setdefault((scenario, level_n), {})[label] = estimate
    detections = [
        detect(combine_repetitions(by[spec.reference, float(q)]),
               combine_repetitions(by[name, float(q)]), scenario=name, level_n=float(q),
               friction_force_n=spec.friction_force_n, band_hz=band,
               confidence=spec.analysis.confidence)
        for name in names if name != spec.reference for q in spec.levels_n]
    return PlanResult(detections, z_threshold(spec.analysis.confidence), seeds)
