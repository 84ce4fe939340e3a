"""The campaign folder: run placement, resume rules, refusal of foreign folders, nothing lost."""

import json
import os
from pathlib import Path

import pytest

from rig.manifest import CampaignFolder, FolderError, campaign_identity, plan_runs


def _marker_complete(path: Path) -> bool:
    return path.read_text() == "complete"


def _folder(tmp_path: Path, config: str = "a: 1\n") -> CampaignFolder:
    return CampaignFolder(tmp_path / "out", campaign_identity("demo", config), _marker_complete)


def test_plan_order_and_ids() -> None:
    plan = plan_runs(["safe", "bolt"], [1.0, 5.0], 2)
    assert [r.run_id for r in plan[:3]] == ["safe/L1-1N/rep01", "safe/L1-1N/rep02",
                                           "safe/L2-5N/rep01"]
    assert len(plan) == 8


def test_resume_skips_complete_and_sets_aside_incomplete(tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    plan = plan_runs(["safe"], [1.0], 3)
    assert folder.prepare(plan, "a: 1\n", resume=False) == plan
    for run, text in zip(plan[:2], ["complete", "partial"], strict=True):
        folder.run_path(run).parent.mkdir(parents=True, exist_ok=True)
        folder.run_path(run).write_text(text)
    folder.write_manifest(plan)
    states = [r["state"] for r in json.loads((folder.root / "manifest.json").read_text())["runs"]]
    assert states == ["complete", "incomplete", "todo"]
    with pytest.raises(FolderError, match="--resume"):
        folder.prepare(plan, "a: 1\n", resume=False)
    todo = folder.prepare(plan, "a: 1\n", resume=True)
    assert todo == plan[1:]
    aside = folder.set_aside(plan[1])
    assert aside is not None and aside.read_text() == "partial"
    assert folder.run_path(plan[0]).read_text() == "complete"


@pytest.mark.parametrize("setup, match", [
    ("other", "holds another campaign"),
    ("junk", "not empty and not a campaign folder"),
    ("torn", "unreadable manifest"),
])
def test_foreign_folders_are_refused(tmp_path: Path, setup: str, match: str) -> None:
    plan = plan_runs(["safe"], [1.0], 1)
    root = tmp_path / "out"
    if setup == "other":
        _folder(tmp_path, "a: 2\n").prepare(plan, "a: 2\n", resume=False)
    else:
        root.mkdir()
        (root / ("manifest.json" if setup == "torn" else "notes.txt")).write_text("{")
    with pytest.raises(FolderError, match=match):
        _folder(tmp_path).prepare(plan, "a: 1\n", resume=True)


def test_a_folder_holding_only_this_campaigns_plan_is_taken_and_resumed(tmp_path: Path) -> None:
    root = tmp_path / "out"
    root.mkdir()
    plan_text = json.dumps({"plan_version": 1, "campaign": {"name": "demo"}})
    (root / "plan.json").write_text(plan_text)
    plan = plan_runs(["safe"], [1.0], 2)
    folder = _folder(tmp_path)
    assert folder.prepare(plan, "a: 1\n", resume=False) == plan
    folder.run_path(plan[0]).parent.mkdir(parents=True, exist_ok=True)
    folder.run_path(plan[0]).write_text("complete")
    assert folder.prepare(plan, "a: 1\n", resume=True) == plan[1:]
    assert (root / "plan.json").read_text() == plan_text


@pytest.mark.parametrize("content, match", [
    ('{"plan_version": 1, "campaign": {"name": "paper"}}',
     "holds a plan of campaign 'paper', this one is 'demo'"),
    ("{", "plan.json: unreadable plan"),
])
def test_a_folder_with_another_or_a_garbled_plan_is_refused(tmp_path: Path, content: str,
                                                            match: str) -> None:
    (tmp_path / "out").mkdir()
    (tmp_path / "out/plan.json").write_text(content)
    with pytest.raises(FolderError, match=match):
        _folder(tmp_path).prepare(plan_runs(["safe"], [1.0], 1), "a: 1\n", resume=False)


def test_a_locked_folder_refuses_a_second_writer_and_is_free_after(tmp_path: Path) -> None:
    folder = _folder(tmp_path)
    plan = plan_runs(["safe"], [1.0], 1)
    with folder.lock():
        with pytest.raises(FolderError, match=rf"out: in use by another rig acquire \(PID "
                                              rf"{os.getpid()} on .*, since 20\d\d-"):
            with _folder(tmp_path).lock():
                pass
        assert folder.prepare(plan, "a: 1\n", resume=False) == plan  # its lock file is no run
    with _folder(tmp_path).lock():    # freed at the end of the block
        pass
