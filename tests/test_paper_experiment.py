"""The paper's experiment (Section 5.2), reduced for CI: the trend directions on the simulated rig.

`configs/paper-experiment.yaml` itself, cut to its two end levels (1 and 13 N: beta = 15 and 1.15)
and three repetitions, acquired with `rig.campaign.run_campaign` and analysed as `rig analyze` does
(`analysis.campaign_data.scan_campaign`, `analysis.study.analyze`). The assertions are the paper's
directions, not its numbers: the bolt removal's error grows with beta (Eq. 27's band error at
beta = 15 above the one at beta = 1.15), the damper removal's falls with beta (Eq. 28's eps and the
band error at beta = 1.15 above those at beta = 15). The runs are seeded: the same result every
time. docs/paper-experiment.md gives the full campaign's numbers.
"""

from pathlib import Path

import pytest
import yaml

from analysis.campaign_data import RunSettings, scan_campaign
from analysis.study import StudyResult, analyze
from rig.campaign import Selection, run_campaign
from rig.config import load_campaign

ROOT = Path(__file__).parents[1]
LEVELS_N = [1.0, 13.0]  # the two ends of the paper's beta range: the directions' test

pytestmark = pytest.mark.xdist_group("paper")  # one worker acquires the module's campaign, once
REPETITIONS = 3


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory) -> StudyResult:
    """The reduced campaign, acquired on two workers and analysed."""
    tmp = tmp_path_factory.mktemp("paper")
    spec = yaml.safe_load((ROOT / "configs/paper-experiment.yaml").read_text())
    spec["rig"]["plant"] = str(ROOT / "configs/plant/pantograph.yaml")
    spec["levels_n"], spec["repetitions"] = LEVELS_N, REPETITIONS
    path = tmp / "paper-reduced.yaml"
    path.write_text(yaml.safe_dump(spec))
    summaries = run_campaign(load_campaign(path), out=tmp / "out", selection=Selection(),
                             resume=False, realtime=False, confirm=lambda _: True,
                             report=lambda _: None, workers=2)
    assert [s.status for s in summaries] == ["complete"] * 3 * len(LEVELS_N) * REPETITIONS
    return analyze(scan_campaign(tmp / "out", RunSettings(), workers=2))


def _by_level(result: StudyResult, scenario: str) -> dict[float, tuple[float, float]]:
    """level_n (N) -> (eps of Eq. 28, band error of Eq. 27 in m/N) of one scenario."""
    return {d.level_n: (d.error, d.error_eq27) for d in result.detections
            if d.scenario == scenario}


@pytest.mark.slow
def test_every_run_is_used_with_the_campaigns_analysis(result: StudyResult) -> None:
    assert not result.problems
    assert result.band_hz == (1.0, 7.0)
    assert result.threshold == pytest.approx(3.0, abs=1e-3)
    assert {(d.scenario, d.level_n, d.repetitions, d.reference_repetitions)
            for d in result.detections} == {(s, q, REPETITIONS, REPETITIONS)
                                            for s in ("bolt-removed", "damper-removed")
                                            for q in LEVELS_N}
    betas = {d.level_n: d.beta for d in result.detections}
    assert betas[1.0] == pytest.approx(15.0) and betas[13.0] == pytest.approx(15 / 13)


@pytest.mark.slow
def test_bolt_removal_error_grows_with_beta(result: StudyResult) -> None:
    errors = _by_level(result, "bolt-removed")
    # Eq. (27)'s band error: beta = 15 (1 N) at least twice beta = 1.15 (13 N)
    assert errors[1.0][1] > 2.0 * errors[13.0][1]


@pytest.mark.slow
def test_damper_removal_error_falls_with_beta(result: StudyResult) -> None:
    errors = _by_level(result, "damper-removed")
    # eps of Eq. (28) and the band error: beta = 1.15 (13 N) above beta = 15 (1 N)
    assert errors[13.0][0] > 2.0 * errors[1.0][0]
    assert errors[13.0][1] > 2.0 * errors[1.0][1]
