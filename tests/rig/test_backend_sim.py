"""rig.backends.sim: the simulated plant behind the backend protocol."""

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from rig.backends.base import Backend, BackendError
from rig.backends.sim import SimBackend
from sim.plant import Plant, load_plant

PANTOGRAPH = Path(__file__).resolve().parents[2] / "configs" / "plant" / "pantograph.yaml"
CONFIG = load_plant(PANTOGRAPH)
DRIVE = (0.8 * np.sin(2 * np.pi * 3.0 * np.arange(2000) * 1e-3)).tolist()


def test_open_describes_the_plant() -> None:
    backend: Backend = SimBackend(CONFIG, "bolt-removed", seed=4)
    info = backend.open()
    assert (info.kind, info.cycle_s, info.drive_limit_v) == ("sim", 1e-3, 10.0)
    assert info.description == "simulated plant 'pantograph', scenario 'bolt-removed', seed 4"
    assert info.details["scenario"] == "bolt-removed" and info.details["seed"] == "4"
    assert "base-hinge-left+base-hinge-right" in info.details["friction_static_kinetic"]


def test_exchange_steps_the_plant_and_reuses_one_sample() -> None:
    backend = SimBackend(CONFIG, "safe", seed=5)
    backend.open()
    plant = Plant(CONFIG, "safe", seed=5)
    first = backend.exchange(DRIVE[0])
    got = []
    for u in DRIVE:
        sample = backend.exchange(u)
        assert sample is first and sample.ok and sample.bad_cycles == 0
        got.append((sample.force_n, sample.displacement_m))
    plant.step(DRIVE[0])
    expected = [plant.step(u) for u in DRIVE]
    assert_array_equal(got, expected)
    assert np.ptp(np.array(got)[:, 1]) > 1e-4  # the pan head moves by counts


def test_open_again_restarts_the_same_run() -> None:
    backend = SimBackend(CONFIG, "damper-removed", seed=6)
    runs = []
    for _ in range(2):
        backend.open()
        runs.append([backend.exchange(u).force_n for u in DRIVE[:500]])
        backend.close()
    assert runs[0] == runs[1]


def test_close_twice_and_exchange_when_closed() -> None:
    backend = SimBackend(CONFIG)
    with pytest.raises(BackendError, match=r"exchange: expected an open backend"):
        backend.exchange(0.0)
    backend.open()
    backend.exchange(0.1)
    backend.close()
    backend.close()
    assert backend.plant is None
    with pytest.raises(BackendError, match=r"exchange: expected an open backend"):
        backend.exchange(0.0)
