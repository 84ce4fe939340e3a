"""What a campaign's run files hold and what writing them costs: the identity of the campaign
each belongs to (as resolved once, an edit of the file since changes nothing), and the drive
profile learned from a run read back in blocks, not whole."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import pytest

import analysis.dataset
from analysis.dataset import read_run
from rig.campaign import Selection, run_campaign
from rig.config import load_campaign
from rig.manifest import campaign_identity


def _run(campaign: object, out: Path, workers: int) -> list:
    return run_campaign(campaign, out=out, selection=Selection(), resume=False, realtime=False,
                        confirm=lambda _: True, report=lambda _: None, workers=workers)


def test_every_run_file_names_the_campaign_it_belongs_to(tmp_path: Path, sim_campaign) -> None:
    path = sim_campaign("ident", seed=4, scenarios=("safe", "bolt-removed"), duration_s=12)
    text = path.read_text()
    campaign = load_campaign(path)
    path.write_text(text.replace("seed: 4", "seed: 5"))   # edited once loaded: changes nothing
    summaries = _run(campaign, tmp_path / "out", workers=2)
    assert sorted(s.status for s in summaries) == ["complete", "complete"]
    identity = json.loads((tmp_path / "out/manifest.json").read_text())["identity"]
    assert identity == campaign_identity("ident", text)
    for run_id in ("safe/L1-5N/rep01", "bolt-removed/L1-5N/rep01"):
        run = read_run(tmp_path / f"out/runs/{run_id}.h5")
        assert run.run_metadata().campaign_identity == identity
        assert "seed: 4" in run.config_yaml


def test_the_profile_is_learned_from_the_run_file_read_in_blocks(
        tmp_path: Path, sim_campaign, monkeypatch: pytest.MonkeyPatch) -> None:
    # a 1800 s run read back whole took 479 MB: the learning must ask h5py for a block at a time
    monkeypatch.setattr(analysis.dataset, "BLOCK_ROWS", 2048, raising=False)
    reads: list[int] = []
    getitem = h5py.Dataset.__getitem__

    def spy(self: h5py.Dataset, key: object) -> object:
        value = getitem(self, key)
        if self.name == "/samples":
            reads.append(len(value))
        return value

    monkeypatch.setattr(h5py.Dataset, "__getitem__", spy)
    out = tmp_path / "out"
    summaries = _run(load_campaign(sim_campaign("blocks", seed=1, duration_s=12)), out, 1)
    assert [s.status for s in summaries] == ["complete"]
    assert (out / "feedforward/safe/L1-5N.json").exists()
    with h5py.File(out / "runs/safe/L1-5N/rep01.h5") as f:
        assert f["samples"].shape[0] > 5 * 2048
    assert reads and max(reads) <= 2048, reads
