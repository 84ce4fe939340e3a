"""sim.piecewise: each phase's closed form against the matrix exponential of the state augmented
with the forcing, the monodromy matrix against finite differences, grazing events between grid
points, and the mirrored half period."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from sim.model_config import load_model_file
from sim.phases import PhaseSystems
from sim.piecewise import propagate
from sim.steady import steady_state

FIG2 = load_model_file(Path(__file__).resolve().parents[2] / "configs/paper/fig2.yaml").safe


def _augmented_flow(mass: np.ndarray, stiffness: np.ndarray, damping: np.ndarray, rho: float,
                    force: np.ndarray, load: np.ndarray, start: float, z0: np.ndarray,
                    duration: float) -> np.ndarray:
    """z(start + duration) of rho^2 M x'' + rho C x' + K x = sin(tau) force - load, by expm of
    the state (z, sin tau, cos tau, 1) (a second, independent method)."""
    m = mass.shape[0]
    inv = np.linalg.inv(mass)
    a = np.zeros((2 * m + 3, 2 * m + 3))
    a[:m, m:2 * m] = np.eye(m)
    a[m:2 * m, :m] = -inv @ stiffness / rho**2
    a[m:2 * m, m:2 * m] = -inv @ damping / rho
    a[m:2 * m, 2 * m] = inv @ force / rho**2
    a[m:2 * m, 2 * m + 2] = -inv @ load / rho**2
    a[2 * m, 2 * m + 1] = 1.0  # (sin)' = cos
    a[2 * m + 1, 2 * m] = -1.0  # (cos)' = -sin
    y0 = np.concatenate([z0, [math.sin(start), math.cos(start), 1.0]])
    return (scipy.linalg.expm(a * duration) @ y0)[:2 * m]


def test_slip_phase_matches_the_augmented_matrix_exponential() -> None:
    rho, beta, s = 0.8, 0.7, -1
    systems = PhaseSystems(FIG2, rho)
    z0, start, duration = np.array([0.3, -0.2, -0.5, 0.4]), 0.4, 1.3
    q = systems.slip.modal(start, z0, beta * s)
    exact = systems.slip.state(start + duration, start, q, beta * s)
    e_d, e_j = np.eye(2)[1], np.eye(2)[0]
    reference = _augmented_flow(FIG2.mass, FIG2.stiffness, FIG2.damping, rho, e_d,
                                beta * s * e_j, start, z0, duration)
    np.testing.assert_allclose(exact, reference, rtol=1e-11, atol=1e-13)


def test_stick_phase_matches_the_augmented_matrix_exponential() -> None:
    """While m1 sticks at x1* the free mass 2 feels sin(tau) and the spring preload -K21 x1*."""
    rho, x_stuck = 1.3, 0.15
    systems = PhaseSystems(FIG2, rho)
    z_free, start, duration = np.array([0.2, -0.6]), 2.0, 0.9
    q = systems.stick.modal(start, z_free, x_stuck)
    exact = systems.stick.state(start + duration, start, q, x_stuck)
    reference = _augmented_flow(FIG2.mass[1:, 1:], FIG2.stiffness[1:, 1:], FIG2.damping[1:, 1:],
                                rho, np.array([1.0]), FIG2.stiffness[1:, 0] * x_stuck, start,
                                z_free, duration)
    np.testing.assert_allclose(exact, reference, rtol=1e-11, atol=1e-13)


@pytest.mark.parametrize(("rho", "beta"), [(1.5, 0.25), (0.5, 1.0), (0.9, 4.0), (0.1, 0.25)])
@pytest.mark.parametrize("duration", [math.pi, 2 * math.pi])
def test_monodromy_matches_central_differences(rho: float, beta: float,
                                               duration: float) -> None:
    """Transition and saltation matrices at slip-stick, stick-slip and reversal events."""
    state = steady_state(FIG2, rho, beta)
    systems = PhaseSystems(FIG2, rho)
    assert state.state is not None
    z = state.state
    period = propagate(systems, beta, state.section, z, duration=duration, jacobian=True)
    assert period.monodromy is not None
    numeric = np.zeros_like(period.monodromy)
    h = 1e-6 * np.abs(z).max()
    for k in range(z.size):
        dz = np.zeros_like(z)
        dz[k] = h
        plus = propagate(systems, beta, state.section, z + dz, duration=duration).end_state
        minus = propagate(systems, beta, state.section, z - dz, duration=duration).end_state
        numeric[:, k] = (plus - minus) / (2 * h)
    scale = np.abs(period.monodromy).max()
    np.testing.assert_allclose(period.monodromy, numeric, atol=1e-6 * scale)


@pytest.mark.parametrize(("excess", "breaks"), [(1e-8, True), (-1e-8, False)])
def test_a_breakaway_that_only_grazes_the_level_is_found(excess: float, breaks: bool) -> None:
    """Stuck at rest on the steady fully-stuck orbit, the holding force is |W| sin(tau + phi);
    with mu beta = |W| / (1 + excess) it exceeds the level only within ~1e-4 rad of its peak,
    far less than a grid step: the sign change of its slope there finds it."""
    rho = 1.5
    systems = PhaseSystems(FIG2, rho)
    amplitude = systems.stuck_amplitude()
    beta = amplitude / (1 + excess)
    start = 0.0
    z = np.zeros(4)
    z[[1, 3]] = np.imag(systems.stick.harmonic * np.exp(1j * start))  # x2, x2' on the orbit
    assert systems.stick.step > 1e-3
    period = propagate(systems, beta, start, z)
    peak = (math.pi / 2 - np.angle(systems.hold_harmonic)) % math.pi  # first peak of |lam|
    if breaks:
        release = period.phases[0].end
        assert period.phases[0].mode == 0 and period.phases[1].mode != 0
        assert release == pytest.approx(peak, abs=2e-4)
    else:
        assert len(period.phases) == 1 and period.phases[0].mode == 0


def test_completed_half_period_equals_the_full_period() -> None:
    """z(tau + pi) = -z(tau) for the unique orbit: mirroring the half period gives the same
    phases and end state as integrating the full period."""
    state = steady_state(FIG2, 0.5, 1.0)
    systems = PhaseSystems(FIG2, 0.5)
    assert state.state is not None
    half = propagate(systems, 1.0, state.section, state.state, duration=math.pi)
    full = propagate(systems, 1.0, state.section, state.state)
    mirrored = half.completed()
    assert [ph.mode for ph in mirrored.phases] == [ph.mode for ph in full.phases]
    np.testing.assert_allclose([ph.end for ph in mirrored.phases],
                               [ph.end for ph in full.phases], atol=1e-9)
    np.testing.assert_allclose(mirrored.end_state, full.end_state, atol=1e-9)
