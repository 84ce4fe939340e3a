"""The decision across response channels and its Šidák correction, on safe-against-safe splits of
a recorded campaign (`rig.testing.campaign`, four response channels, independent sensor noise).

eps of Eq. (28) is a band mean of |z(f)|, not a normal variable: on these 4 + 4 splits it stays
near 0.5 (0.25-1.0 measured), so at the default 99.73 % no channel raises a false alarm with or
without the correction. The correction's effect is measured at a confidence whose per-channel
threshold lies within eps's spread: c = 0.5 (z = 0.674 uncorrected, 1.410 corrected for m = 4).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from analysis.campaign_data import scan_campaign
from analysis.damage import DamageError, Detection, false_alarm_split, z_threshold
from analysis.decision import decide, per_channel_confidence
from rig.stimulus.excitation import ChirpConfig
from rig.testing.campaign import FakeResponse, FakeScenario, record_campaign

CYCLE_S = 5e-3
CHIRP = ChirpConfig(f_start_hz=0.0, f_stop_hz=10.0, duration_s=40.0, fade_in_s=1.0,
                    fade_out_s=1.0)
ANALYSIS = {"band_hz": [1.0, 7.0], "confidence": 0.9973, "resolution_hz": 0.25}

SPLITS = 24
REPETITIONS = 8
RESPONSES = tuple(FakeResponse(f"n{i}", node=f"n{i}", stiffness_n_per_m=k, noise=1e-4)
                  for i, k in enumerate((3000.0, 5000.0, 7000.0)))


def test_sidak_per_channel_confidence_and_threshold() -> None:
    assert per_channel_confidence(0.9973, 1) == 0.9973
    c_4 = per_channel_confidence(0.9973, 4)
    assert c_4 ** 4 == pytest.approx(0.9973, rel=1e-12)
    assert z_threshold(c_4) == pytest.approx(3.4, abs=0.01)  # 3 -> 3.40 for 4 channels
    assert per_channel_confidence(0.9973, 4, "none") == 0.9973
    with pytest.raises(DamageError, match="correction: expected one of"):
        per_channel_confidence(0.9973, 4, "bonferroni")  # type: ignore[arg-type]


def test_a_decision_is_detected_when_any_channel_is() -> None:
    def test(response: str, detected: bool) -> Detection:
        return Detection("bolt", 5.0, 0.4, 4.0 if detected else 1.0, 3.4, detected, 6, 6, 0.0,
                         response)

    d = decide([test("a", False), test("b", True)], confidence=0.9973, channels=2)
    assert d.detected and d.detected_by == ("b",) and d.channels == ("a", "b")
    assert d.per_channel_confidence == pytest.approx(0.9973 ** 0.5)
    assert not decide([test("a", False)], confidence=0.9973, channels=2).detected
    with pytest.raises(DamageError, match="expected one scenario and level"):
        decide([test("a", True), Detection("x", 1.0, None, 0, 3, False, 2, 2, 0, "b")],
               confidence=0.9973, channels=2)


@pytest.fixture(scope="module")
def split_errors(tmp_path_factory: pytest.TempPathFactory) -> np.ndarray:
    """eps of every channel (columns: displacement, n0, n1, n2) on SPLITS seeded random splits of
    the safe repetitions into two halves of 4."""
    root = tmp_path_factory.mktemp("splits") / "fake"
    safe = FakeScenario("safe", damaged=False, responses=RESPONSES)
    record_campaign(root, [safe], [5.0], REPETITIONS, noise=(5e-3, 1e-4), cycle_s=CYCLE_S,
                    chirp=CHIRP, analysis=ANALYSIS)
    runs = sorted((r for r in scan_campaign(root, workers=1).runs if r.used),
                  key=lambda r: r.repetition)
    assert len(runs) == REPETITIONS
    names = [c.name for c in runs[0].responses]
    assert names == ["displacement", "n0", "n1", "n2"]
    rng = np.random.default_rng(2024)
    errors = []
    for _ in range(SPLITS):
        order = rng.permutation(REPETITIONS)
        errors.append([false_alarm_split({runs[i].run_id: runs[i].estimates[n] for i in order},
                                         level_n=5.0, band_hz=(1.0, 7.0), response=n).error
                       for n in names])
    return np.array(errors)


def _false_alarms(errors: np.ndarray, confidence: float, correction: str) -> int:
    """Splits on which any channel's eps exceeds its threshold (the decision's false alarms)."""
    c_m = per_channel_confidence(confidence, errors.shape[1], correction)  # type: ignore[arg-type]
    return int(np.sum(np.any(errors > z_threshold(c_m), axis=1)))


@pytest.mark.parametrize("confidence", [0.9973, 0.5])
def test_the_family_wise_false_alarms_stay_within_what_the_confidence_allows(
        split_errors: np.ndarray, confidence: float) -> None:
    """Over 24 splits, the corrected decisions' false alarms <= the 99.7 % binomial quantile of
    24 trials at 1 - confidence (1 at 99.73 %, 19 at 50 %)."""
    bound = int(stats.binom.ppf(0.997, SPLITS, 1 - confidence))
    assert _false_alarms(split_errors, confidence, "sidak") <= bound


def test_without_the_correction_the_family_wise_rate_is_higher(split_errors: np.ndarray) -> None:
    """At c = 0.5, each channel alone alarms on a few splits, any of the four on more of them
    (the channels' noise is independent): uncorrected, the decision's false alarms exceed every
    single channel's, and the corrected decision's; with the correction there are fewer."""
    z = z_threshold(0.5)
    single = np.sum(split_errors > z, axis=0)
    uncorrected = _false_alarms(split_errors, 0.5, "none")
    corrected = _false_alarms(split_errors, 0.5, "sidak")
    print(f"single channels {single.tolist()}, any uncorrected {uncorrected}, "
          f"corrected {corrected} of {SPLITS}")
    assert uncorrected > single.max()
    assert corrected < uncorrected
    # the default confidence: no false alarm either way (eps never near z = 3)
    assert _false_alarms(split_errors, 0.9973, "none") == 0
