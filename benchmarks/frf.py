"""Cost of one run's FRF (100 s at 1 kHz, paper defaults) against three direct scipy Welch calls.

Prints JSON: seconds per run for `analysis.frf.frf_with_coherence` and for the baseline
(`welch(x)`, `welch(y)`, `csd(x, y)` on the same data, measured in the same process), their ratio,
and the extrapolated cost of a paper-scale campaign (3 scenarios x 7 levels x 15 repetitions).
"""

from __future__ import annotations

import json
import time

import numpy as np
from scipy import signal

from analysis.frf import frf_with_coherence

FS = 1000.0
RUNS_PER_CAMPAIGN = 3 * 7 * 15


def _best_of(fn, repeats: int = 5) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    t = np.arange(100_000) / FS
    x = 10.0 * np.sin(np.pi * 0.1 * t**2)
    noise = 1e-6 * np.random.default_rng(0).normal(size=t.size)
    y = signal.lfilter([1e-5], [1.0, -0.99], x) + noise
    opts = {"fs": FS, "nperseg": 20_000, "noverlap": 10_000}

    def baseline() -> None:
        signal.welch(x, **opts)
        signal.welch(y, **opts)
        signal.csd(x, y, **opts)

    ours = _best_of(lambda: frf_with_coherence(x, y, FS, band_hz=(0.0, 10.0)))
    base = _best_of(baseline)
    print(json.dumps({"frf_with_coherence_s": ours, "scipy_three_calls_s": base,
                      "ratio": ours / base,
                      "paper_campaign_frf_s": ours * RUNS_PER_CAMPAIGN}, indent=2))


if __name__ == "__main__":
    main()
