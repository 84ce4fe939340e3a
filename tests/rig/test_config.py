"""Campaign files: valid ones load with defaults filled in; bad ones name file, line, key, value."""

from pathlib import Path

import pytest
import yaml

from rig.config import load_campaign
from sim.schema.configfile import ConfigError

GOOD = """\
name: t
rig: {backend: sim, plant: plant.yaml, seed: 3}
scenarios:
  - name: safe
  - name: bolt
    damaged: true
reference: safe
levels_n: [1, 7]
repetitions: 2
limits: {max_force_n: 50, max_displacement_m: 0.05, max_drive_v: 10, max_drive_slew_v_per_s: 1000}
"""


PANTOGRAPH = Path(__file__).parents[2] / "configs/plant/pantograph.yaml"


def _write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "plant.yaml").write_text(PANTOGRAPH.read_text(encoding="utf-8"))
    path = tmp_path / "campaign.yaml"
    path.write_text(text)
    return path


def test_good_campaign_resolves_paths_and_defaults(tmp_path: Path) -> None:
    campaign = load_campaign(_write(tmp_path, GOOD))
    resolved = yaml.safe_load(campaign.resolved_yaml())
    assert resolved["rig"]["plant"] == str((tmp_path / "plant.yaml").resolve())
    assert resolved["chirp"]["f_stop_hz"] == 10.0 and resolved["analysis"]["band_hz"] == [1.0, 7.0]
    assert campaign.output == Path("out") / "t"
    # resolved once: the plant file is loaded and validated with the campaign
    assert campaign.plant_path == (tmp_path / "plant.yaml").resolve()
    assert campaign.plant is not None and campaign.plant.cycle_s == 1e-3


def test_a_bad_plant_file_is_refused_when_the_campaign_loads(tmp_path: Path) -> None:
    path = _write(tmp_path, GOOD)
    (tmp_path / "plant.yaml").write_text("# a plant\n")
    with pytest.raises(ConfigError, match=r"plant\.yaml:1: \(top level\): the file is empty"):
        load_campaign(path)


def test_the_repository_demo_campaign_loads() -> None:
    campaign = load_campaign(Path(__file__).parents[2] / "configs" / "demo.yaml")
    assert [s.name for s in campaign.spec.scenarios] == ["safe", "bolt-removed"]


@pytest.mark.parametrize("old, new, match", [
    ("levels_n: [1, 7]", "levels_n: [1, -7]", r"campaign.yaml:8: levels_n\[1\]: .*greater than 0"),
    ("reference: safe", "reference: intact", r":7: reference: expected one of the scenarios"),
    ("repetitions: 2", "repetitions: 2\ncolour: red", r":10: colour: unknown key \(got 'red'\)"),
    ("  - name: bolt\n", "  - name: safe\n", r":5: scenarios\[1\]\.name: duplicate scenario"),
    ("plant: plant.yaml", "plant: nowhere.yaml", r"rig\.plant: no such file"),
    ("backend: sim, plant: plant.yaml,", "backend: ethercat,", r":2: rig\.bus: the ethercat"),
    ("seed: 3}", "seed: 3, interface: ecm0}", r":2: rig\.interface: only the ethercat backend "
                                             r"has an interface \(got 'ecm0'\)"),
    ("max_force_n: 50", "max_force_n: -5", r":10: limits\.max_force_n: .*greater than 0"),
])
def test_bad_campaigns_are_refused_with_file_line_and_key(tmp_path: Path, old: str, new: str,
                                                         match: str) -> None:
    assert old in GOOD
    with pytest.raises(ConfigError, match=match):
        load_campaign(_write(tmp_path, GOOD.replace(old, new)))


def test_every_problem_of_a_file_is_reported_at_once(tmp_path: Path) -> None:
    text = GOOD.replace("repetitions: 2", "repetitions: 0").replace("[1, 7]", "[1, x]")
    with pytest.raises(ConfigError) as info:
        load_campaign(_write(tmp_path, text))
    assert len(info.value.problems) == 2


@pytest.mark.parametrize("old, new, expected", [
    ("name: t", "name: '..'", "campaign.yaml:1: name: '..' is the parent folder in a path, not a "
                              "campaign's own folder; choose another name (got '..')"),
    ("name: t", "name: .", "campaign.yaml:1: name: '.' is the folder itself in a path, not a "
                           "campaign's own folder; choose another name (got '.')"),
    ("  - name: bolt\n", "  - name: '..'\n", "campaign.yaml:5: scenarios[1].name: '..' is the "
     "parent folder in a path, not a scenario's own folder; choose another name (got '..')"),
    *[("  - name: bolt\n", f"  - name: {name}\n", f"campaign.yaml:5: scenarios[1].name: "
       "reserved: the campaign folder's layout uses analysis, aside, feedforward, runs; choose "
       f"another name (got '{name}')") for name in ("aside", "runs", "feedforward", "analysis")],
])
def test_names_that_are_path_components_or_layout_folders_are_refused(
        tmp_path: Path, old: str, new: str, expected: str) -> None:
    # `.`/`..` as a campaign's name wrote into the working folder; a scenario `aside` was silently
    # left out by rig analyze (run files below an aside/ folder are set-aside runs)
    with pytest.raises(ConfigError) as info:
        load_campaign(_write(tmp_path, GOOD.replace(old, new)))
    assert [p.replace(str(tmp_path) + "/", "") for p in info.value.problems] == [expected]


@pytest.mark.parametrize("text", [
    "name: &n [*n]\n",
    "name: !!python/name:os.system\n",
])
def test_the_campaign_file_is_read_by_the_bounded_loader(tmp_path: Path, text: str) -> None:
    with pytest.raises(ConfigError, match=r"campaign\.yaml:[12]: "):
        load_campaign(_write(tmp_path, text))
