"""`rig plan`'s prediction file and its comparison with a measured campaign (`rig analyze`).

The plan file (`plan.json`, written by `rig plan` into the campaign folder, `PLAN_VERSION` 1)::

    {"plan_version": 1, "campaign": {"name", "identity", "scenarios", "reference", "levels_n"},
     "seeds", "threshold", "confidence", "band_hz": [low, high] (Hz),
     "detections": [{scenario, level_n (N), beta, error (eps), threshold, detected, repetitions,
                     reference_repetitions, error_eq27 (m/N)}]}

`compare(plan, result, identity)`: one row per damaged scenario and level found on either side,
predicted beside measured ("-" where a side has none), and the number of decisions that agree. A
plan of another campaign (name) or another reference is refused (`PlanMismatch`); a changed
campaign file (identity), another band or confidence, or levels the plan does not cover are
warnings: the rows are still shown, with the warning beside them.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from analysis.damage import Detection
from analysis.study import StudyResult

__all__ = ["PLAN_FILE", "PLAN_VERSION", "Plan", "PlanComparison", "PlanFileError", "PlanMismatch",
           "PlanRow", "compare", "decision_text", "number_text", "plan_document", "read_plan",
           "write_plan"]

PLAN_FILE = "plan.json"
PLAN_VERSION = 1
_NUMBERS = ("level_n", "error", "threshold", "error_eq27")
_INTEGERS = ("repetitions", "reference_repetitions")


class PlanFileError(ValueError):
    """A plan file that cannot be read; the message names the file and key, expected vs got."""


class PlanMismatch(PlanFileError):
    """A plan of another campaign than the data's; the message names both."""


@dataclass(frozen=True)
class Plan:
    """A read plan file: its campaign (name, identity, scenarios, reference, levels_n in N), the
    open-loop runs per scenario and level (`seeds`), the test's z, confidence and band (Hz)."""

    path: Path
    name: str
    identity: str
    scenarios: tuple[str, ...]
    reference: str
    levels_n: tuple[float, ...]
    seeds: int
    threshold: float
    confidence: float
    band_hz: tuple[float, float]
    detections: tuple[Detection, ...]


@dataclass(frozen=True)
class PlanRow:
    """One damaged scenario and level (N): the predicted and the measured test, None if absent."""

    scenario: str
    level_n: float
    predicted: Detection | None
    measured: Detection | None

    @property
    def beta(self) -> float | None:
        """beta = F / Q0 (1) of the measurement, else of the plan."""
        return next((d.beta for d in (self.measured, self.predicted) if d and d.beta), None)

    @property
    def agree(self) -> bool | None:
        """Both decisions equal; None when a side is missing."""
        if self.predicted is None or self.measured is None:
            return None
        return self.predicted.detected == self.measured.detected


@dataclass(frozen=True)
class PlanComparison:
    """Predicted beside measured (`rows`), or no rows and the reason in `warnings`."""

    path: Path
    seeds: int | None
    rows: list[PlanRow] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def compared(self) -> int:
        """Rows with both a predicted and a measured decision."""
        return sum(r.agree is not None for r in self.rows)

    @property
    def agreed(self) -> int:
        """Rows whose predicted and measured decisions are the same."""
        return sum(r.agree is True for r in self.rows)

    def agreement(self) -> str:
        """The sentence of the report: how many decisions agree, of how many compared."""
        if not self.compared:
            return "no decision of the plan has a measured counterpart"
        return (f"plan and measurement agree on {self.agreed} of {self.compared} decisions "
                f"(plan from {self.seeds} open-loop runs per scenario and level)")

    def summary(self) -> dict[str, Any]:
        """The report's JSON `plan` section (NaN kept as float: the writer makes it null)."""
        return {"file": str(self.path), "seeds": self.seeds, "compared": self.compared,
                "agree": self.agreed, "warnings": list(self.warnings),
                "rows": [{"scenario": r.scenario, "level_n": r.level_n, "beta": r.beta,
                          "predicted": _decision(r.predicted), "measured": _decision(r.measured),
                          "agree": r.agree} for r in self.rows]}


def plan_document(detections: Sequence[Detection], *, seeds: int, threshold: float,
                  confidence: float, band_hz: tuple[float, float], name: str, identity: str,
                  scenarios: Sequence[str], reference: str, levels_n: Sequence[float]
                  ) -> dict[str, Any]:
    """The plan file's content (module docstring) for `rig plan`'s result."""
    return {"plan_version": PLAN_VERSION,
            "campaign": {"name": name, "identity": identity, "scenarios": list(scenarios),
                         "reference": reference, "levels_n": [float(q) for q in levels_n]},
            "seeds": seeds, "threshold": threshold, "confidence": confidence,
            "band_hz": [float(b) for b in band_hz],
            "detections": [{k: _finite(v) for k, v in asdict(d).items()} for d in detections]}


def write_plan(document: dict[str, Any], path: str | Path) -> None:
    """Write a `plan_document` to `path` (strict JSON), creating its folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(document, indent=1, allow_nan=False) + "\n")


def read_plan(path: str | Path) -> Plan:
    """Read and check a plan file; `PlanFileError` names the file, key, expected and got."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFileError(f"{path}: cannot read the plan file ({exc})") from None
    except json.JSONDecodeError as exc:
        raise PlanFileError(f"{path}: not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("plan_version") != PLAN_VERSION:
        got = doc.get("plan_version") if isinstance(doc, dict) else type(doc).__name__
        raise PlanFileError(f"{path}: plan_version: expected {PLAN_VERSION} (a file of `rig "
                            f"plan`), got {got!r}")
    campaign = _get(path, doc, "campaign", dict)
    detections = _get(path, doc, "detections", list)
    band = _get(path, doc, "band_hz", list)
    if len(band) != 2 or not all(_is_number(b) for b in band):
        raise PlanFileError(f"{path}: band_hz: expected [low, high] in Hz, got {band!r}")
    return Plan(
        path=path, name=_get(path, campaign, "name", str, "campaign."),
        identity=_get(path, campaign, "identity", str, "campaign."),
        scenarios=tuple(_get(path, campaign, "scenarios", list, "campaign.")),
        reference=_get(path, campaign, "reference", str, "campaign."),
        levels_n=tuple(float(q) for q in _get(path, campaign, "levels_n", list, "campaign.")),
        seeds=_get(path, doc, "seeds", int), threshold=float(_get(path, doc, "threshold", float)),
        confidence=float(_get(path, doc, "confidence", float)),
        band_hz=(float(band[0]), float(band[1])),
        detections=tuple(_detection(path, i, d) for i, d in enumerate(detections)))


def compare(plan: Plan, result: StudyResult, identity: str | None = None) -> PlanComparison:
    """Predicted beside measured per damaged scenario and level (module docstring).

    identity: the data's campaign identity (its `manifest.json`), None when unknown. Raises
    `PlanMismatch` when the plan is of another campaign or reference than the data.
    """
    names = Counter(r.campaign for r in result.runs if r.used and r.campaign)
    data_name = names.most_common(1)[0][0] if names else None
    if data_name is not None and data_name != plan.name:
        raise PlanMismatch(f"{plan.path}: a plan of campaign {plan.name!r}, the data in "
                           f"{result.root} are of campaign {data_name!r}: not compared")
    if plan.reference != result.reference:
        raise PlanMismatch(f"{plan.path}: predicted against reference {plan.reference!r}, the "
                           f"analysis uses {result.reference!r}: not compared")
    warnings = []
    if identity is not None and identity != plan.identity:
        warnings.append(f"{plan.path}: planned for campaign file {plan.identity!r}, the data "
                        f"were acquired with {identity!r} (the campaign file changed between)")
    if tuple(result.band_hz) != plan.band_hz or not math.isclose(result.confidence,
                                                                 plan.confidence):
        warnings.append(f"{plan.path}: predicted over {_band(plan.band_hz)} at "
                        f"{plan.confidence:g} confidence, analysed over {_band(result.band_hz)} "
                        f"at {result.confidence:g}: the decisions are of different tests")
    predicted = {(d.scenario, d.level_n): d for d in plan.detections}
    measured = {(d.scenario, d.level_n): d for d in result.detections
                if d.response == result.primary}  # the plan predicts the driven point
    order = list(dict.fromkeys(list(plan.scenarios) + [d.scenario for d in result.detections]))
    keys = sorted(predicted.keys() | measured.keys(), key=lambda k: (order.index(k[0]), k[1]))
    rows = [PlanRow(s, q, predicted.get((s, q)), measured.get((s, q))) for s, q in keys]
    uncovered = [f"{s} at {q:g} N" for s, q in measured if (s, q) not in predicted]
    if uncovered:
        warnings.append(f"{plan.path}: no prediction for {', '.join(uncovered)}")
    return PlanComparison(plan.path, plan.seeds, rows, warnings)


def decision_text(d: Detection | None) -> str:
    """DETECTED, not detected, or '-' without a test."""
    return "-" if d is None else "DETECTED" if d.detected else "not detected"


def number_text(value: float | None) -> str:
    """3 significant digits, '-' for None or NaN."""
    return "-" if value is None or not math.isfinite(value) else f"{value:.3g}"


def _decision(d: Detection | None) -> dict[str, Any] | None:
    if d is None:
        return None
    return {"error": d.error, "error_eq27": d.error_eq27, "detected": d.detected,
            "threshold": d.threshold, "repetitions": d.repetitions}


def _detection(path: Path, i: int, raw: object) -> Detection:
    where = f"{path}: detections[{i}]"
    if not isinstance(raw, dict):
        raise PlanFileError(f"{where}: expected an object, got {raw!r}")
    values = {}
    for f in fields(Detection):
        if f.name not in raw and f.default is not MISSING:
            continue  # a key newer than the plan (response): its default
        value = raw.get(f.name)
        if f.name in _NUMBERS:
            ok = value is None or _is_number(value)   # null: NaN in the plan
            value = math.nan if value is None else float(value) if ok else value
        elif f.name in _INTEGERS:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif f.name == "beta":
            ok = value is None or _is_number(value)
        else:
            ok = isinstance(value, bool if f.name == "detected" else str)
        if not ok:
            raise PlanFileError(f"{where}.{f.name}: expected the type of Detection.{f.name} "
                                f"({f.type}), got {value!r}")
        values[f.name] = value
    return Detection(**values)


def _get(path: Path, doc: dict[str, Any], key: str, kind: type, prefix: str = "") -> Any:
    value = doc.get(key)
    ok = _is_number(value) if kind is float else (
        isinstance(value, kind) and not isinstance(value, bool))
    if not ok:
        raise PlanFileError(f"{path}: {prefix}{key}: expected {kind.__name__}, got {value!r}")
    return value


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _finite(value: object) -> object:
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _band(band: Sequence[float]) -> str:
    return f"{band[0]:g}-{band[1]:g} Hz"
