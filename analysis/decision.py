"""One decision per scenario and level across its response channels, the family-wise false-alarm
rate held at the chosen confidence.

With m response channels each tested by Eq. (28) (`analysis.damage.detect`) the level is
DETECTED when any channel's eps exceeds its threshold. Tested each at the confidence c, m
independent channels of an intact structure would raise at least one false alarm with the
probability 1 - c^m (m = 4 at c = 0.9973: 1.1 %, four times the 0.27 % asked for). The Šidák
correction tests each channel at

    c_m = c^(1 / m),  z_m = z_threshold(c_m)

so that the probability of no false alarm over the m channels is c_m^m = c when they are
independent (and at least c when they are positively correlated, Šidák 1967). `correction`
"none" keeps c per channel (the family-wise rate then grows with m: measured in
tests/analysis/test_decision.py and docs/frf-and-damage.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from analysis.damage import DamageError, Detection, z_threshold

__all__ = ["CORRECTIONS", "Correction", "Decision", "decide", "per_channel_confidence"]

Correction = Literal["sidak", "none"]
CORRECTIONS: tuple[str, ...] = ("sidak", "none")


@dataclass(frozen=True)
class Decision:
    """The decision of one scenario at one level (Q0, N) over its channels' z-tests `tests` (one
    `Detection` per response, each against `per_channel_threshold`): detected when any is;
    confidence: the family-wise one asked for (1); beta: friction force / Q0 (1, None unknown)."""

    scenario: str
    level_n: float
    beta: float | None
    detected: bool
    tests: tuple[Detection, ...]
    correction: Correction
    confidence: float
    per_channel_confidence: float
    per_channel_threshold: float

    @property
    def channels(self) -> tuple[str, ...]:
        """The response channels tested, in order."""
        return tuple(t.response for t in self.tests)

    @property
    def detected_by(self) -> tuple[str, ...]:
        """The channels whose eps exceeds the per-channel threshold."""
        return tuple(t.response for t in self.tests if t.detected)


def per_channel_confidence(confidence: float, channels: int,
                           correction: Correction = "sidak") -> float:
    """The confidence of each of `channels` z-tests: c^(1 / m) (Šidák) or c ("none")."""
    if correction not in CORRECTIONS:
        raise DamageError(f"correction: expected one of {list(CORRECTIONS)}, got {correction!r}")
    if channels < 1:
        raise DamageError(f"channels: expected at least 1 response channel, got {channels}")
    z_threshold(confidence)  # checks 0 < confidence < 1
    return confidence ** (1.0 / channels) if correction == "sidak" else confidence


def decide(tests: Sequence[Detection], *, confidence: float, channels: int,
           correction: Correction = "sidak") -> Decision:
    """The decision over `tests`, one scenario and level's z-tests made at
    `per_channel_confidence(confidence, channels, correction)` (`channels`: the m of the
    correction, the responses analysed, even where a channel's test could not be made)."""
    if not tests:
        raise DamageError("tests: expected at least one channel's z-test, got none")
    first = tests[0]
    same = all((t.scenario, t.level_n) == (first.scenario, first.level_n) for t in tests)
    if not same:
        raise DamageError(f"tests: expected one scenario and level ({first.scenario!r} at "
                          f"{first.level_n:g} N), got "
                          f"{sorted({(t.scenario, t.level_n) for t in tests})}")
    if len(tests) > channels:
        raise DamageError(f"channels: expected at least the {len(tests)} tests, got {channels}")
    c_m = per_channel_confidence(confidence, channels, correction)
    return Decision(scenario=first.scenario, level_n=first.level_n, beta=first.beta,
                    detected=any(t.detected for t in tests), tests=tuple(tests),
                    correction=correction, confidence=confidence, per_channel_confidence=c_m,
                    per_channel_threshold=z_threshold(c_m))
