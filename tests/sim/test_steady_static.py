"""sim.steady at low frequency: the static limit of Eq. (A.7) for fig2 (j = 1, d = 2, lambda = 4).

Eq. (A.7), x1 = (1 - beta) / lambda and x2 = (1 - beta + lambda) / lambda, are the peak values of
the quasi-static hysteresis loop (inertia and damping dropped from Eq. 3): m2 transmits the force,
x2 - x1 = sin(tau), and m1 sticks at the peak +-(1 - beta) / lambda until sin(tau) - lambda x1
reaches -+beta, then slides with lambda x1 = sin(tau) +- beta. They are not first-harmonic
amplitudes: the loop's first harmonic (computed here from the loop) is larger than the peak, and
the solver's first harmonic approaches that one, its peaks approach Eq. (A.7).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from numpy.polynomial.legendre import leggauss

from sim.model_config import load_model_file
from sim.phases import PhaseSystems
from sim.piecewise import propagate
from sim.steady import steady_state

FIG2 = load_model_file(Path(__file__).resolve().parents[2] / "configs/paper/fig2.yaml").safe
LAMBDA = 4.0


def quasi_static_harmonic(beta: float) -> tuple[complex, complex]:
    """First harmonics (X1, X2) of the quasi-static loop, by Gauss-Legendre on its smooth
    pieces over the half period [pi/2, 3 pi/2] (the other half is its mirror)."""
    nodes, weights = leggauss(100)

    def integral(f: Callable[[np.ndarray], np.ndarray], lo: float, hi: float) -> complex:
        u = lo + 0.5 * (hi - lo) * (nodes + 1)
        return complex(0.5 * (hi - lo) * np.sum(weights * f(u) * np.exp(-1j * u)))

    release = math.pi - math.asin(1 - 2 * beta)  # sin(tau) - lambda x1 = -beta
    peak = (1 - beta) / LAMBDA
    half = (integral(lambda u: np.full_like(u, peak), math.pi / 2, release)
            + integral(lambda u: (np.sin(u) + beta) / LAMBDA, release, 1.5 * math.pi))
    x1 = 2j / math.pi * half
    return x1, x1 + 1.0  # x2 = x1 + sin(tau)


@pytest.mark.parametrize("beta", [0.25, 0.5, 0.75])
def test_peaks_approach_eq_a7_and_harmonics_the_quasi_static_loop(beta: float) -> None:
    peak_1, peak_2 = (1 - beta) / LAMBDA, (1 - beta + LAMBDA) / LAMBDA
    harmonic_1, harmonic_2 = quasi_static_harmonic(beta)
    errors = []
    for rho in (0.05, 0.01):
        state = steady_state(FIG2, rho, beta, samples=20000)
        assert state.regime == "stick-slip" and state.state is not None and state.x is not None
        systems = PhaseSystems(FIG2, rho)
        period = propagate(systems, beta, state.section, state.state)
        stuck_at = max(ph.p for ph in period.phases if ph.mode == 0)  # m1's peak: it sticks
        error = max(abs(stuck_at - peak_1), abs(state.x[:, 1].max() - peak_2),
                    abs(state.harmonic[0] - harmonic_1), abs(state.harmonic[1] - harmonic_2))
        errors.append(error)
    assert errors[1] < 1e-3  # at rho = 0.01, on values of 0.06 .. 1.2
    assert errors[1] < errors[0] / 5  # converging as rho -> 0


@pytest.mark.parametrize("beta", [0.25, 0.5, 0.75])
def test_eq_a7_is_a_peak_not_a_first_harmonic(beta: float) -> None:
    """The loop's first harmonic |X1| exceeds the peak (1 - beta) / lambda by 10 % or more."""
    harmonic_1, _ = quasi_static_harmonic(beta)
    assert abs(harmonic_1) > 1.1 * (1 - beta) / LAMBDA
