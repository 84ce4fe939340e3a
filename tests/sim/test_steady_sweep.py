"""sim.sweep: sweeps equal point-by-point solutions whatever the number of workers, carry the
linear limits, and the refined rho grid concentrates points at resonances."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim.linear import frf, modes, stuck_frf
from sim.model import Chain, ModelError, Structure
from sim.model_config import load_model_file
from sim.steady import steady_state
from sim.sweep import rho_grid, sweep

FIG2 = load_model_file(Path(__file__).resolve().parents[2] / "configs/paper/fig2.yaml").safe
RHO = np.linspace(0.3, 2.0, 12)
BETA = [0.0, 0.5, 4.0]


def test_sweep_equals_single_points_and_does_not_depend_on_workers() -> None:
    serial = sweep(FIG2, RHO, BETA, workers=1)
    parallel = sweep(FIG2, RHO, BETA, workers=2)
    assert serial.harmonic.shape == (3, 12, 2) and serial.regime.shape == (3, 12)
    assert serial.converged.all()
    np.testing.assert_allclose(parallel.harmonic, serial.harmonic, rtol=1e-8, atol=1e-9)
    assert (parallel.regime == serial.regime).all()
    for b, beta in enumerate(BETA):
        for r in (0, 5, 11):
            point = steady_state(FIG2, RHO[r], beta)
            np.testing.assert_allclose(serial.harmonic[b, r], point.harmonic, rtol=1e-8,
                                       atol=1e-9)
            assert serial.regime[b, r] == point.regime
            assert serial.stops_per_cycle[b, r] == point.stops_per_cycle
    assert set(serial.regime[0]) == {"frictionless"}
    np.testing.assert_allclose(serial.harmonic[0], serial.frictionless, rtol=1e-12)


def test_sweep_carries_the_frictionless_and_fully_stuck_curves() -> None:
    result = sweep(FIG2, RHO, [1.0], workers=1)
    np.testing.assert_allclose(result.frictionless, frf(FIG2, RHO), rtol=1e-13)
    assert result.fully_stuck is not None
    np.testing.assert_allclose(result.fully_stuck, stuck_frf(FIG2, RHO), rtol=1e-13)
    stuck = result.regime[0] == "stuck"
    assert stuck.any()
    np.testing.assert_allclose(result.harmonic[0, stuck], result.fully_stuck[stuck],
                               rtol=1e-12, atol=1e-15)
    sdof = Chain.from_structure(Structure.chain([1.0], [1.0], [0.1]), driven=0, contact=0)
    assert sweep(sdof, [0.5, 1.5], [0.2], workers=1).fully_stuck is None
    assert sweep(FIG2.frictionless(), [0.5], [0.2], workers=1).fully_stuck is None


def test_from_rest_and_continuation_agree_for_mu_one() -> None:
    continued = sweep(FIG2, RHO, [0.25, 2.0], workers=1)
    rest = sweep(FIG2, RHO, [0.25, 2.0], start="rest", workers=1)
    np.testing.assert_allclose(continued.harmonic, rest.harmonic, rtol=1e-8, atol=1e-9)


def test_mu_above_one_follows_each_branch_in_one_task() -> None:
    """mu > 1: one task per beta, so the branch followed does not depend on `workers`."""
    chain = replace(FIG2, mu=2.0)
    rho = np.linspace(1.0, 0.6, 5)  # down from the sliding resonance
    one = sweep(chain, rho, [1.0], workers=1)
    two = sweep(chain, rho, [1.0], workers=2)
    np.testing.assert_allclose(two.harmonic, one.harmonic, rtol=1e-10)
    assert (two.regime == one.regime).all()


def test_refined_grid_is_dense_at_resonances() -> None:
    grid = rho_grid(FIG2, 0.05, 3.0, 400)
    assert grid.size == 400 and grid[0] == 0.05 and grid[-1] == 3.0
    assert np.all(np.diff(grid) > 0)
    uniform_step = (3.0 - 0.05) / 399
    for omega in (*modes(FIG2).frequencies, *modes(FIG2.stuck()).frequencies):
        near = np.abs(grid - omega).argmin()
        assert np.diff(grid)[min(near, grid.size - 2)] < 0.1 * uniform_step
    np.testing.assert_allclose(rho_grid(FIG2, 0.1, 2.0, 5, refine=False),
                               np.linspace(0.1, 2.0, 5))


@pytest.mark.parametrize(("rho", "beta", "kwargs", "message"), [
    ([], [1.0], {}, "rho: expected a non-empty 1-D grid"),
    ([0.0, 1.0], [1.0], {}, "rho: expected finite values > 0"),
    ([np.nan], [1.0], {}, "rho: expected finite values > 0"),
    ([1.0], [], {}, "beta: expected a non-empty 1-D grid"),
    ([1.0], [-0.5], {}, "beta: expected finite values >= 0"),
    ([1.0], [1.0], {"start": "middle"}, "start: expected one of continuation, rest"),
    ([1.0], [1.0], {"workers": 0}, "workers: expected an integer >= 1"),
])
def test_sweep_bad_input(rho: list, beta: list, kwargs: dict, message: str) -> None:
    with pytest.raises(ModelError, match=message):
        sweep(FIG2, rho, beta, **kwargs)


@pytest.mark.parametrize(("args", "message"), [
    ((0.0, 1.0, 10), "start, stop: expected finite 0 < start < stop"),
    ((2.0, 1.0, 10), "start, stop: expected finite 0 < start < stop"),
    ((0.1, np.inf, 10), "start, stop: expected finite 0 < start < stop"),
    ((0.1, 1.0, 1), "n: expected an integer >= 2"),
])
def test_rho_grid_bad_input(args: tuple, message: str) -> None:
    with pytest.raises(ModelError, match=message):
        rho_grid(FIG2, *args)
