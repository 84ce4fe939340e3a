"""Tests of `analysis.error` (Eq. 27): closed forms, a second quadrature, options and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from analysis.error import ErrorInputError, error, normalized_error


def sdof(rho: np.ndarray, xi: float) -> np.ndarray:
    """Transmissibility of a unit SDOF oscillator, 1 / (1 - rho^2 + 2 i xi rho)."""
    return 1.0 / (1.0 - rho**2 + 2j * xi * rho)


def test_linear_integrand_is_exact():
    # |X_S - X_D| = rho on [0, 2]: mean 1; the trapezoidal rule is exact for a linear integrand.
    rho = np.linspace(0.0, 2.0, 7)
    assert error(np.ones_like(rho), 1.0 + rho, rho) == pytest.approx(1.0, rel=1e-14)


def test_sub_band_interpolates_edges():
    rho = np.linspace(0.0, 2.0, 5)  # edges 0.3 and 1.7 fall between points
    assert error(np.zeros_like(rho), rho, rho, band=(0.3, 1.7)) == pytest.approx(1.0, rel=1e-14)


def test_complex_difference_against_quad():
    # Two SDOF FRFs (xi 5 % and 1 %) on a fine grid against adaptive quadrature of the closed form.
    rho = np.linspace(0.0, 3.0, 30001)
    numeric = error(sdof(rho, 0.05), sdof(rho, 0.01), rho)
    exact, _ = quad(lambda r: abs(sdof(r, 0.05) - sdof(r, 0.01)), 0.0, 3.0, points=[1.0],
                    limit=500, epsabs=1e-12)
    assert numeric == pytest.approx(exact / 3.0, rel=1e-4)


def test_readings_of_the_difference():
    rho = np.linspace(0.0, 1.0, 11)
    turning = np.exp(1j * 3.0 * rho)
    # same magnitude, opposite sign: complex 2, magnitudes and dB 0
    assert error(turning, -turning, rho) == pytest.approx(2.0, rel=1e-14)
    assert error(turning, -turning, rho, difference="magnitude") == pytest.approx(0.0, abs=1e-14)
    assert error(turning, -turning, rho, difference="db") == pytest.approx(0.0, abs=1e-12)
    # a factor of 10 is 20 dB at every point
    assert error(turning, 10 * turning, rho, difference="db") == pytest.approx(20.0, rel=1e-12)


def test_magnitude_reading_is_a_lower_bound():
    rng = np.random.default_rng(1)
    rho = np.linspace(0.1, 2.0, 50)
    safe = rng.normal(size=(20, 50)) + 1j * rng.normal(size=(20, 50))
    damaged = rng.normal(size=(20, 50)) + 1j * rng.normal(size=(20, 50))
    complex_ = error(safe, damaged, rho)
    magnitude = error(safe, damaged, rho, difference="magnitude")
    assert magnitude.shape == (20,)
    assert np.all(magnitude <= complex_ + 1e-15)
    assert np.all(magnitude < complex_)  # strict for random phases


def test_leading_axes_are_independent_curves():
    rho = np.linspace(0.0, 3.0, 101)
    safe = np.stack([sdof(rho, 0.05), sdof(rho, 0.1)])
    damaged = sdof(rho, 0.02)  # broadcasts against both rows
    rows = error(safe, damaged, rho)
    assert rows.shape == (2,)
    for row, x in zip(rows, safe, strict=True):
        assert row == pytest.approx(error(x, damaged, rho), rel=1e-15)


def test_where_skips_points_by_interpolation():
    rho = np.linspace(0.0, 2.0, 9)
    damaged = 1.0 + rho
    broken = damaged.copy()
    broken[[3, 8]] = [1e6, np.nan]  # untrusted values at two points, one at the band edge
    used = np.isfinite(broken) & (broken < 1e5)
    clean = error(np.ones_like(rho), damaged, rho)
    skipped = error(np.ones_like(rho), broken, rho, where=used)
    # inside: exact (linear integrand); at the right edge the last used value is held
    assert skipped == pytest.approx(clean - 0.25 * 0.25 / 2 / 2.0, rel=1e-12)


def test_normalized_error():
    rho = np.linspace(0.0, 3.0, 301)
    ref_safe, ref_damaged = sdof(rho, 0.05), sdof(rho, 0.02)
    assert normalized_error(ref_safe, ref_damaged, ref_safe, ref_damaged, rho) == pytest.approx(1.0)
    gap = ref_damaged - ref_safe
    twice = normalized_error(ref_safe, ref_safe + 2 * gap, ref_safe, ref_damaged, rho)
    assert twice == pytest.approx(2.0, rel=1e-12)
    rows = normalized_error(np.stack([ref_safe] * 3), ref_safe + np.outer([0, 1, 3], gap),
                            ref_safe, ref_damaged, rho)
    np.testing.assert_allclose(rows, [0.0, 1.0, 3.0], rtol=1e-12, atol=1e-15)


GRID = np.linspace(0.0, 1.0, 5)
ONES = np.ones(5)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"rho": [0.0]}, r"rho: expected a 1-D grid of at least 2 points"),
    ({"rho": [[0.0, 1.0]]}, r"rho: expected a 1-D grid"),
    ({"rho": [0.0, 0.5, 0.5, 0.7, 1.0]}, r"rho: expected finite, strictly increasing"),
    ({"rho": [0.0, 0.5, np.nan, 0.7, 1.0]}, r"rho: expected finite"),
    ({"safe": np.ones(4)}, r"safe/damaged: expected shapes that broadcast"),
    ({"safe": np.ones(4), "damaged": np.ones(4)}, r"expected 5 points along the last axis"),
    ({"damaged": [1, 1, np.nan, 1, 1]}, r"safe/damaged: expected finite values"),
    ({"damaged": [1, 1, 0, 1, 1], "difference": "db"}, r"nonzero magnitudes for difference='db'"),
    ({"difference": "phase"}, r"difference: expected one of \['complex', 'magnitude', 'db'\]"),
    ({"band": (0.5, 0.2)}, r"band: expected rho_i < rho_f within the grid \[0, 1\], got \(0.5"),
    ({"band": (-0.1, 0.5)}, r"band: expected rho_i < rho_f within the grid"),
    ({"band": (0.3, 0.4)}, r"band/where: expected at least 2 used points"),
    ({"where": [True, False, False, False, False]}, r"band/where: expected at least 2 used"),
    ({"where": [True, False]}, r"where: expected a shape that broadcasts to \(5,\)"),
])
def test_bad_input(kwargs, match):
    args = {"safe": ONES, "damaged": 2 * ONES, "rho": GRID} | kwargs
    with pytest.raises(ErrorInputError, match=match):
        error(args.pop("safe"), args.pop("damaged"), args.pop("rho"), **args)


def test_zero_reference_is_rejected():
    with pytest.raises(ErrorInputError, match=r"reference: expected a nonzero reference error"):
        normalized_error(ONES, 2 * ONES, ONES, ONES, GRID)


def test_error_input_error_is_a_value_error():
    assert issubclass(ErrorInputError, ValueError)
