"""Events of a stick or slip phase: where x_j' reaches 0, or |holding force| the static level.

Within a phase (`sim.phases.LinearSystem`) an event function is g = sigma F + kappa with
F(tau) = Re sum r_k e^{L_k (tau - tau_a)} + Im(c e^{i (tau - tau_a)}): the contact's velocity while
sliding, the holding force while stuck. Each event is bracketed on a grid of at least 24 points
per period of the fastest eigenvalue (precomputed exponentials), value and slope: a sign change
between two grid points, or a local minimum of g between them that reaches zero (a grazing event
the values alone miss), and then located by safeguarded Newton on the exact solution. What can
still be missed is a dip within the first grid step of a phase, or two extrema within one step.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from sim.phases import LinearSystem, PhaseSystems

__all__ = ["breakaway", "slip_stop"]

Scalar = Callable[[float], tuple[float, float]]  # tau -> (value, derivative) of an event function
_BLOCK = 128  # grid samples evaluated at a time


def _refine(fun: Scalar, a: float, b: float, fa: float, fb: float) -> float:
    """The root in [a, b] of fun (-> value, derivative) with fun(a) = fa and fun(b) = fb of the
    other sign: from the secant point, Newton steps kept inside the shrinking bracket, bisection
    when a step leaves it."""
    positive_left = fa > 0
    x = a + (b - a) * fa / (fa - fb)
    if not a < x < b:
        x = 0.5 * (a + b)
    for _ in range(100):
        f, df = fun(x)
        if (f > 0) == positive_left:
            a = x
        else:
            b = x
        tol = 4e-16 * max(1.0, abs(x))
        if b - a <= tol or f == 0.0:
            return x
        step = x - f / df if df != 0.0 else 0.5 * (a + b)
        if abs(step - x) <= tol:
            return step
        x = step if a < step < b else 0.5 * (a + b)
    return x


def _terms(eigenvalues: NDArray[np.complex128], weights: NDArray[np.complex128]
           ) -> list[tuple[complex, complex]]:
    return list(zip(eigenvalues.tolist(), weights.tolist(), strict=True))


def _evaluate(terms: list[tuple[complex, complex]], c: complex, dt: float
              ) -> tuple[float, float, float]:
    """F = Re sum w e^{l dt} + Im(c e^{i dt}) and its first two derivatives (plain complex
    arithmetic: faster than numpy for a few terms)."""
    value = slope = curvature = 0j
    for eigenvalue, weight in terms:
        e = cmath.exp(eigenvalue * dt) * weight
        value += e
        slope += eigenvalue * e
        curvature += eigenvalue * eigenvalue * e
    ph = c * complex(math.cos(dt), math.sin(dt))
    return value.real + ph.imag, slope.real + ph.real, curvature.real - ph.imag


def _grid_count(system: LinearSystem, start: float, end: float) -> int:
    """How many grid times start + k step (k = 1..) lie strictly before `end`."""
    count = min(int((end - start) / system.step), system.table.shape[0] - 1)
    while count > 0 and start + count * system.step >= end:
        count -= 1
    return count


def _first_root(system: LinearSystem, r: NDArray[np.complex128], c: complex, start: float,
                end: float, branches: list[tuple[float, float]]) -> tuple[float, int] | None:
    """The first tau in (start, end] where one of g_b = sigma_b F + kappa_b (>= 0 at `start`)
    reaches 0, and which b; F(tau) = Re sum r e^{L (tau - start)} + Im(c e^{i (tau - start)}).

    F and F' are sampled at start + k step (k = 1..count) and at `end`, a block of samples at a
    time (blocks also keep each product small enough that OpenBLAS does not spread it over
    threads, which costs milliseconds on a busy machine), until a block holds an event.
    """
    terms = _terms(system.eigenvalues, r)
    count = _grid_count(system, start, end)
    # how far F can sag between two grid points below the lower of them: step^2 / 8 max|F''|
    sag = system.step**2 / 8 * (float(np.abs(r * system.eigenvalues**2).sum()) + abs(c))
    functions = []
    for sigma, kappa in branches:

        def g(tau: float, sigma: float = sigma, kappa: float = kappa) -> tuple[float, float]:
            value, slope, _ = _evaluate(terms, c, tau - start)
            return sigma * value + kappa, sigma * slope

        def dg(tau: float, sigma: float = sigma) -> tuple[float, float]:
            _, slope, curvature = _evaluate(terms, c, tau - start)
            return sigma * slope, sigma * curvature

        functions.append((g, dg, sigma, kappa))
    previous = (start, *_evaluate(terms, c, 0.0)[:2])
    k = 1
    while k <= count + 1:
        stop = min(k + _BLOCK, count + 1)  # grid samples k .. stop - 1, then `end` if last
        last = stop == count + 1
        size = stop - k + 1 + last
        times, f, df = np.empty(size), np.empty(size), np.empty(size)
        times[0], f[0], df[0] = previous
        times[1:stop - k + 1] = start + system.step * np.arange(k, stop)
        phasors = c * system.phasors[k:stop]
        f[1:stop - k + 1] = (system.table[k:stop] @ r).real + phasors.imag
        df[1:stop - k + 1] = (system.slopes[k:stop] @ r).real + phasors.real
        if last:
            times[-1] = end
            f[-1], df[-1], _ = _evaluate(terms, c, end - start)
        found: tuple[float, int] | None = None
        for index, (g, dg, sigma, kappa) in enumerate(functions):
            root = _block_root(g, dg, times, sigma * f + kappa, sigma * df, sag, k == 1)
            if root is not None and (found is None or root < found[0]):
                found = (root, index)
        if found is not None:
            return found
        previous = (times[-1], f[-1], df[-1])
        k = stop + 1 if last else stop
    return None


def _block_root(g: Scalar, dg: Scalar, times: NDArray[np.float64], values: NDArray[np.float64],
                slopes: NDArray[np.float64], sag: float, first: bool) -> float | None:
    """The first root of g within one block of samples (times[0]: the last sample of the
    previous block, where g > 0, or the phase start); `sag` bounds how far g can fall between
    two samples below the lower one. A sign change between two samples is bracketed there; a
    dip below 0 between two samples (a grazing event the values do not show) is found at the
    local minimum of g, where its slope changes sign. In the first block the interval from the
    phase start, where g may start at 0, is not searched for dips."""
    if first and values[1] <= 0.0:  # g has a root at (or next to) the start: find g > 0 after it
        right, f_right = times[1], values[1]
        for _ in range(40):
            left = times[0] + 0.5 * (right - times[0])
            f_left = g(left)[0]
            if f_left > 0.0:
                return _refine(g, left, right, f_left, f_right)
            right, f_right = left, f_left
        return times[0]
    hits = np.flatnonzero(values[1:] <= 0.0)
    k = int(hits[0]) + 1 if hits.size else values.size
    lowest = 1 if first else 0
    pairs = slice(lowest, max(k - 1, lowest))  # intervals wholly before the first sign change
    after = slice(lowest + 1, max(k, lowest + 1))
    dips = ((slopes[pairs] < 0.0) & (slopes[after] > 0.0)
            & (np.minimum(values[pairs], values[after]) <= sag))
    for m in np.flatnonzero(dips) + lowest:
        bottom = _refine(dg, times[m], times[m + 1], slopes[m], slopes[m + 1])
        low = g(bottom)[0]
        if low <= 0.0:
            return _refine(g, times[m], bottom, values[m], low)
    if k == values.size:
        return None
    return _refine(g, times[k - 1], times[k], values[k - 1], values[k])


def slip_stop(systems: PhaseSystems, start: float, end: float, q: NDArray[np.complex128],
              s: int) -> float | None:
    """First tau in (start, end] where s x_j' reaches 0, or None."""
    system, row = systems.slip, systems.n + systems.j
    c = system.harmonic[row] * complex(math.cos(start), math.sin(start))
    found = _first_root(system, system.vectors[row] * q, c, start, end, [(float(s), 0.0)])
    return None if found is None else found[0]


def breakaway(systems: PhaseSystems, beta: float, start: float, end: float,
              q: NDArray[np.complex128], x_stuck: float) -> float | None:
    """First tau in (start, end] where |lam| reaches mu beta while stuck, or None."""
    level = systems.mu * beta
    c = systems.hold_harmonic * complex(math.cos(start), math.sin(start))
    offset = systems.hold_static * x_stuck
    # lam = F + offset: level - lam >= 0 and level + lam >= 0 while stuck
    found = _first_root(systems.stick, systems.hold_modal * q, c, start, end,
                        [(-1.0, level - offset), (1.0, level + offset)])
    return None if found is None else found[0]
