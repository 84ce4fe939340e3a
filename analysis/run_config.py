"""What `rig analyze` reads of a run's resolved campaign configuration (`start/config_yaml`),
typed: `reference`, `friction_force_n`, `analysis.band_hz`, `analysis.confidence`,
`analysis.resolution_hz`, `chirp.f_start_hz` and `chirp.f_stop_hz`.

    config = run_config(run.config_yaml)      # RunConfig; RunFileError names a bad key

A key that is absent (or null, or a file without configuration) is None, and the analysis takes
its default; a key present with a value of the wrong kind (a section that is a list, a band of
text, a confidence of 2) is a `RunFileError` naming it and the value: the run is left out with
it, as a crafted or damaged file must be.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from sim.schema.configfile import ConfigError, parse_data
from sim.schema.runfile import RunFileError

__all__ = ["RunConfig", "run_config"]


@dataclass(frozen=True)
class RunConfig:
    """The keys of the module docstring; None: not in the configuration. Hz, N, 1."""

    reference: str | None = None
    friction_force_n: float | None = None
    band_hz: tuple[float, float] | None = None
    confidence: float | None = None
    resolution_hz: float | None = None
    f_start_hz: float | None = None
    f_stop_hz: float | None = None


def run_config(text: str) -> RunConfig:
    """The typed keys of a run's configuration text (module docstring)."""
    try:
        data = parse_data(text, "config_yaml") if text.strip() else None
    except ConfigError as exc:  # broken, or hostile (aliases, size, tags): never expanded
        raise RunFileError(f"config_yaml: not YAML: {exc.problems[0]}") from None
    data = _mapping(data, "config_yaml")
    analysis, chirp = _mapping(data.get("analysis"), "analysis"), _mapping(data.get("chirp"),
                                                                           "chirp")
    reference = data.get("reference")
    if reference is not None and not isinstance(reference, str):
        raise RunFileError(f"reference: expected a scenario name, got {reference!r}")
    band = analysis.get("band_hz")
    if band is not None:
        if not (isinstance(band, list | tuple) and len(band) == 2):
            raise RunFileError(f"analysis.band_hz: expected [low, high] Hz, got {band!r}")
        band = (_number(band[0], "analysis.band_hz", 0.0), _number(band[1], "analysis.band_hz"))
        if not band[0] < band[1]:
            raise RunFileError(f"analysis.band_hz: expected low < high, got {list(band)}")
    confidence = analysis.get("confidence")
    if confidence is not None:
        confidence = _number(confidence, "analysis.confidence")
        if not 0.5 < confidence < 1:
            raise RunFileError(f"analysis.confidence: expected 0.5 < confidence < 1, got "
                               f"{confidence!r}")
    return RunConfig(
        reference=reference or None,
        friction_force_n=_optional(data.get("friction_force_n"), "friction_force_n"),
        band_hz=band, confidence=confidence,
        resolution_hz=_optional(analysis.get("resolution_hz"), "analysis.resolution_hz"),
        f_start_hz=_optional(chirp.get("f_start_hz"), "chirp.f_start_hz", 0.0),
        f_stop_hz=_optional(chirp.get("f_stop_hz"), "chirp.f_stop_hz"))


def _mapping(value: Any, key: str) -> Mapping[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise RunFileError(f"{key}: expected a mapping, got {_short(value)}")
    return value


def _optional(value: Any, key: str, minimum: float | None = None) -> float | None:
    return None if value is None else _number(value, key, minimum)


def _number(value: Any, key: str, minimum: float | None = None) -> float:
    """A finite number > 0 (>= `minimum` when given), else `RunFileError` naming `key`."""
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok and (value >= minimum if minimum is not None else value > 0):
        return float(value)
    bound = f">= {minimum:g}" if minimum is not None else "> 0"
    raise RunFileError(f"{key}: expected a finite number {bound}, got {_short(value)}")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
