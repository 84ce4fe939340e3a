"""`rig analyze`: outputs and exit codes (0 complete, 2 bad input, 3 partial) on a small campaign
recorded through the real loop (rig.testing.campaign)."""

from __future__ import annotations

import html
import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from rig.cli.analyze import EXIT_PARTIAL
from rig.cli.app import app
from rig.cli.common import EXIT_INPUT
from rig.testing.campaign import FakeScenario, record_campaign

RUNNER = CliRunner()


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """safe and a 10 % softer 'cracked', one level, 3 repetitions, 20 s chirps at 500 Hz."""
    root = tmp_path_factory.mktemp("cli") / "camp"
    record_campaign(root, [FakeScenario("safe", damaged=False),
                           FakeScenario("cracked", stiffness_n_per_m=3.6e3, damaged=True)],
                    [4.0], 3, friction_force_n=1.0)
    return root


@pytest.fixture
def copy(campaign: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(campaign, tmp_path / "camp"))


def run(*args: str) -> object:
    return RUNNER.invoke(app, ["analyze", *args, "--workers", "1"])


def test_a_complete_campaign(copy: Path, tmp_path: Path) -> None:
    result = run(str(copy), "--json", str(tmp_path / "s.json"), "--uff", str(tmp_path / "f.uff"))
    assert result.exit_code == 0, result.output
    assert "cracked" in result.stdout and "DETECTED" in result.stdout
    assert "result: complete" in result.stdout
    assert (copy / "analysis/report.html").stat().st_size > 10_000
    summary = json.loads((tmp_path / "s.json").read_text())
    assert [(d["scenario"], d["level_n"], d["beta"], d["detected"])
            for d in summary["detections"]] == [("cracked", 4.0, 0.25, True)]
    assert (tmp_path / "f.uff").read_text().count("    58") == 4
    assert f"wrote {copy / 'analysis/report.html'}" in result.stderr


def test_the_exports_for_other_tools(copy: Path, tmp_path: Path) -> None:
    import pyuff
    from scipy.io import loadmat

    result = run(str(copy), "--uff", str(tmp_path / "f.uff"), "--per-run", "--mat",
                 str(tmp_path / "f.mat"), "--tables", str(tmp_path / "tables"))
    assert result.exit_code == 0, result.output
    sets = pyuff.UFF(str(tmp_path / "f.uff")).read_sets()
    assert [(s["func_type"], s["load_case_id"], s["ver_num"]) for s in sets] == [
        (4, 1, 0), (6, 1, 0), (4, 1, 1), (4, 1, 2), (4, 1, 3),  # cracked: mean, coherence, runs
        (4, 2, 0), (6, 2, 0), (4, 2, 1), (4, 2, 2), (4, 2, 3)]  # safe
    assert sets[0]["id2"] == "campaign fake scenario cracked level 4 N load case 1"
    mat = loadmat(tmp_path / "f.mat", simplify_cells=True)
    assert sorted(f["scenario"] for f in mat["frfs"]) == ["cracked", "safe"]
    for name in ("frfs.csv", "detections.csv"):
        assert f"wrote {tmp_path / 'tables' / name}" in result.stderr
    again = run(str(copy), "--tables", str(tmp_path / "tables"))  # never overwritten
    assert again.exit_code == EXIT_INPUT and "--tables: expected a new file" in again.stderr


def test_options_reach_the_analysis(copy: Path, tmp_path: Path) -> None:
    result = run(str(copy), "--band", "2", "6", "--friction-force", "8", "--reference", "safe",
                 "--confidence", "0.95", "--spread", "db", "--sigma", "band", "--out",
                 str(tmp_path / "out"), "--json", str(tmp_path / "s.json"))
    assert result.exit_code == 0, result.output
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["settings"]["band_hz"] == [2.0, 6.0]
    assert summary["settings"]["spread"] == "db" and summary["settings"]["sigma"] == "band"
    assert summary["detections"][0]["beta"] == 2.0
    assert summary["detections"][0]["threshold"] == pytest.approx(1.96, abs=1e-3)
    assert (tmp_path / "out/report.html").exists()


def test_a_corrupt_file_gives_a_partial_result(copy: Path, tmp_path: Path) -> None:
    bad = copy / "runs/cracked/L1-4N/rep02.h5"
    bad.write_bytes(b"garbage")
    result = run(str(copy), "--json", str(tmp_path / "s.json"))
    assert result.exit_code == EXIT_PARTIAL, result.output
    assert "problem: runs/cracked/L1-4N/rep02.h5 (run runs/cracked/L1-4N/rep02.h5): left out: " \
           "unreadable run file" in result.stderr
    assert "PARTIAL" in result.stdout and "DETECTED" in result.stdout
    assert json.loads((tmp_path / "s.json").read_text())["partial"] is True


def test_a_missing_reference_gives_a_partial_result(copy: Path) -> None:
    result = run(str(copy), "--reference", "intact")
    assert result.exit_code == EXIT_PARTIAL, result.output
    assert "reference scenario 'intact' not found" in result.stderr
    assert (copy / "analysis/report.html").exists()


@pytest.mark.parametrize(("args", "match"), [
    (["{missing}"], "data_dir: expected a run file or a folder of run files"),
    (["{empty}"], r"data_dir: expected run files (*.h5) below"),
    (["{copy}", "--spread", "phase"], "expected one of magnitude, db, complex, got 'phase'"),
    (["{copy}", "--band", "7", "1"], "band_hz: expected (low, high) with 0 <= low < high Hz"),
    (["{copy}", "--min-coherence", "2"], "min_coherence: expected 0 <= min_coherence <= 1"),
    (["{copy}", "--uff", "{existing}"], "--uff: expected a new file, got existing"),
    # --json overwrote an existing file while --uff refused: one rule (rig.cli.common.new_file)
    (["{copy}", "--json", "{existing}"], "--json: expected a new file, got existing"),
    (["{only_bad}"], "no usable run"),
])
def test_bad_input_exits_2_with_a_message(copy: Path, tmp_path: Path, args: list[str],
                                          match: str) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "existing.uff").write_text("")
    only_bad = tmp_path / "only_bad"
    only_bad.mkdir()
    (only_bad / "x.h5").write_bytes(b"garbage")
    names = {"missing": tmp_path / "missing", "empty": tmp_path / "empty", "copy": copy,
             "existing": tmp_path / "existing.uff", "only_bad": only_bad}
    result = run(*(a.format(**names) for a in args))
    assert result.exit_code == EXIT_INPUT, result.output
    assert match in " ".join(result.stderr.replace("│", " ").split()), result.stderr
    assert not (copy / "analysis").exists()
    assert (tmp_path / "existing.uff").read_text() == ""


def _plan(path: Path, name: str = "fake", detected: bool = False) -> Path:
    """A plan of the module's campaign predicting 'cracked' at 4 N (eps 2.5 or 7)."""
    from analysis.damage import Detection
    from analysis.planned import plan_document, write_plan

    eps = 7.0 if detected else 2.5
    write_plan(plan_document([Detection("cracked", 4.0, 0.25, eps, 3.0, detected, 3, 3, 1e-5)],
                             seeds=3, threshold=3.0, confidence=0.9973, band_hz=(1.0, 7.0),
                             name=name, identity=f"{name}:x", scenarios=["safe", "cracked"],
                             reference="safe", levels_n=[4.0]), path)
    return path


def test_a_plan_in_the_folder_is_set_beside_the_measurement(copy: Path, tmp_path: Path) -> None:
    _plan(copy / "plan.json")
    result = run(str(copy), "--json", str(tmp_path / "s.json"))
    assert result.exit_code == 0, result.output
    row = next(line.split() for line in result.stdout.splitlines()
               if line.startswith("cracked") and "2.5" in line)
    assert row[:4] == ["cracked", "4", "0.25", "2.5"] and row[-4:] == ["not", "detected",
                                                                        "DETECTED", "NO"]
    assert "plan and measurement agree on 0 of 1 decisions" in result.stdout
    plan = json.loads((tmp_path / "s.json").read_text())["plan"]
    assert (plan["compared"], plan["agree"], plan["file"]) == (1, 0, str(copy / "plan.json"))
    assert "agree on 0 of 1 decisions" in (copy / "analysis/report.html").read_text()
    _plan(tmp_path / "mine.json", detected=True)   # --plan wins over the folder's
    result = run(str(copy), "--plan", str(tmp_path / "mine.json"))
    assert result.exit_code == 0, result.output
    assert "agree on 1 of 1 decisions" in result.stdout


def test_a_bad_found_plan_is_a_warning(copy: Path) -> None:
    (copy / "plan.json").write_text("{garbled")
    result = run(str(copy))
    assert result.exit_code == 0, result.output
    assert f"warning: {copy / 'plan.json'}: not JSON" in result.stderr
    assert "result: complete" in result.stdout
    assert "was not used" in (copy / "analysis/report.html").read_text()
    _plan(copy / "plan.json", name="other")
    result = run(str(copy))
    assert result.exit_code == 0, result.output
    assert "a plan of campaign 'other', the data in" in result.stderr
    assert "of campaign 'fake': not compared" in result.stderr


@pytest.mark.parametrize(("write", "match"), [
    (None, "missing.json: cannot read the plan file"),
    ("{", "missing.json: not JSON"),
    ("other", "a plan of campaign 'other', the data in"),
])
def test_a_bad_plan_option_exits_2(copy: Path, tmp_path: Path, write: str | None,
                                   match: str) -> None:
    path = tmp_path / "missing.json"
    if write == "other":
        _plan(path, name="other")
    elif write is not None:
        path.write_text(write)
    result = run(str(copy), "--plan", str(path))
    assert result.exit_code == EXIT_INPUT, result.output
    assert match in result.stderr
    assert not (copy / "analysis").exists()


# -- one campaign per folder, one crafted file -----------------------------------------------------

@pytest.fixture(scope="module")
def two_campaigns(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A campaign folder with its manifest (identity fake:fake), and the folder of another run of
    the same campaign's name with another identity (another seed, another file): 4 repetitions."""
    base = tmp_path_factory.mktemp("ident")
    scenarios = [FakeScenario("safe", damaged=False),
                 FakeScenario("cracked", stiffness_n_per_m=3.6e3, damaged=True)]
    record_campaign(base / "camp", scenarios, [4.0], 3, friction_force_n=1.0, manifest=True)
    record_campaign(base / "other", scenarios[:1], [4.0], 4, friction_force_n=1.0,
                    identity="fake:0123456789abcdef")
    return base / "camp", base / "other"


@pytest.fixture
def mixed(two_campaigns: tuple[Path, Path], tmp_path: Path) -> Path:
    """The campaign folder with the other campaign's rep04 copied in."""
    camp, other = two_campaigns
    root = Path(shutil.copytree(camp, tmp_path / "camp"))
    shutil.copy(other / "runs/safe/L1-4N/rep04.h5", root / "runs/safe/L1-4N/rep04.h5")
    return root


FOREIGN = ("runs/safe/L1-4N/rep04.h5 (run safe/L1-4N/rep04): left out: of another campaign: "
           "'fake:0123456789abcdef', the folder's manifest is of 'fake:fake' (--include-foreign "
           "uses it)")


def test_a_run_of_another_campaign_is_left_out_and_named(mixed: Path, tmp_path: Path) -> None:
    result = run(str(mixed), "--json", str(tmp_path / "s.json"))
    assert result.exit_code == EXIT_PARTIAL, result.output
    assert f"problem: {FOREIGN}" in result.stderr
    assert "6 of 7 runs used" in result.stdout and "DETECTED" in result.stdout
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["partial"] is True and FOREIGN in summary["problems"]
    runs = {r["file"]: r for r in summary["runs"]}
    assert runs["runs/safe/L1-4N/rep04.h5"]["campaign_identity"] == "fake:0123456789abcdef"
    assert runs["runs/safe/L1-4N/rep01.h5"]["campaign_identity"] == "fake:fake"


def test_include_foreign_uses_it_with_a_note(mixed: Path, tmp_path: Path) -> None:
    result = run(str(mixed), "--include-foreign", "--json", str(tmp_path / "s.json"))
    assert result.exit_code == 0, result.output
    note = ("runs/safe/L1-4N/rep04.h5 (run safe/L1-4N/rep04): of another campaign: "
            "'fake:0123456789abcdef', the folder's manifest is of 'fake:fake': included "
            "(--include-foreign)")
    assert f"note: {note}" in result.stderr and "7 of 7 runs used" in result.stdout
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["partial"] is False and summary["notes"] == [note]
    assert html.escape(note) in (mixed / "analysis/report.html").read_text()


def test_runs_without_an_identity_go_by_the_campaign_name(mixed: Path) -> None:
    # files written before run files recorded their campaign's identity
    import h5py

    for path in (mixed / "runs").rglob("*.h5"):
        with h5py.File(path, "r+") as f:
            del f["start/metadata"].attrs["campaign_identity"]
            if path.name == "rep04.h5":
                f["start/metadata"].attrs["campaign"] = "another"
    result = run(str(mixed))
    assert result.exit_code == EXIT_PARTIAL, result.output
    assert ("left out: of another campaign: 'another' (identity unknown), the folder's manifest "
            "is of 'fake:fake'") in result.stderr
    assert ("warning: 6 run(s) without a campaign identity (written before rig recorded it): "
            "taken as of the folder's campaign by their name") in result.stderr
    assert "6 of 7 runs used" in result.stdout


@pytest.mark.parametrize("workers", ["1", "2"])
def test_one_crafted_run_file_leaves_only_itself_out(copy: Path, workers: str) -> None:
    import h5py
    import yaml

    path = copy / "runs/cracked/L1-4N/rep02.h5"
    with h5py.File(path, "r+") as f:
        data = yaml.safe_load(f["start/config_yaml"][()].decode())
        del f["start/config_yaml"]
        f["start/config_yaml"] = yaml.safe_dump({**data, "analysis": [1, 2]})
    result = RUNNER.invoke(app, ["analyze", str(copy), "--workers", workers])
    assert result.exit_code == EXIT_PARTIAL, result.output
    assert ("problem: runs/cracked/L1-4N/rep02.h5 (run cracked/L1-4N/rep02): left out: bad run "
            "configuration: analysis: expected a mapping, got [1, 2]") in result.stderr
    assert "5 of 6 runs used" in result.stdout and "DETECTED" in result.stdout
