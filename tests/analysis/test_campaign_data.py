"""analysis.campaign_data on a campaign recorded through the real loop (tests/analysis/conftest.py):
grouping by metadata, the per-run FRF against scipy and against the plant, the reasons runs are
left out, the process pool, bad settings."""

from __future__ import annotations

import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from scipy import signal

from analysis.campaign_data import (
    CampaignDataError,
    RunSettings,
    read_record,
    run_files,
    scan_campaign,
)
from analysis.dataset import read_run
from rig.testing.campaign import analytic_frf


def test_runs_are_grouped_by_their_metadata(recorded: Path, spec: SimpleNamespace) -> None:
    data = scan_campaign(recorded, workers=1)
    assert len(data.runs) == 2 * len(spec.levels_n) * spec.repetitions and not data.left_out()
    used = data.used()
    assert sorted(used) == ["bolt", "safe"]
    for levels in used.values():
        assert list(levels) == list(spec.levels_n)
        for runs in levels.values():
            assert [r.repetition for r in runs] == list(range(1, spec.repetitions + 1))
    run = used["bolt"][5.0][2]
    assert run.run_id == "bolt/L2-5N/rep03" and run.path == Path("runs/bolt/L2-5N/rep03.h5")
    assert (run.damaged, used["safe"][5.0][0].damaged) == (True, False)
    assert run.friction_force_n == spec.friction_n and run.reference == "safe"
    assert run.fs_hz == pytest.approx(1 / spec.cycle_s, rel=1e-12)
    assert run.band_hz == (1.0, 7.0) and run.confidence == 0.9973
    assert run.status == "complete" and run.bad_cycles == 0 and run.rows_lost == 0
    assert 0 < run.control_max_db < 1.0 and run.mode == "virtual"
    assert run.software["rig"] and "safe" in run.config_yaml


def test_run_frf_equals_a_direct_scipy_computation(recorded: Path, spec: SimpleNamespace) -> None:
    path = recorded / "runs/bolt/L2-5N/rep01.h5"
    est = read_record(path, RunSettings()).estimate
    run = read_run(path)
    rows = slice(0, int(run.stop["ramp_start_cycle"]))  # the ramp-down is not used
    x, y = run.column("force_n")[rows], run.column("displacement_m")[rows]
    fs = 1 / run.cycle_s
    nperseg = round(fs / spec.resolution_hz)
    f, pxy = signal.csd(x, y, fs=fs, nperseg=nperseg)
    _, pxx = signal.welch(x, fs=fs, nperseg=nperseg)
    _, pyy = signal.welch(y, fs=fs, nperseg=nperseg)
    keep = (f >= spec.resolution_hz - 1e-9) & (f <= 10.0 + 1e-9)  # the excited band, DC excluded
    assert est is not None and est.nperseg == nperseg
    np.testing.assert_allclose(est.f_hz, f[keep], rtol=1e-12)
    np.testing.assert_allclose(est.h, (pxy / pxx)[keep], rtol=1e-9)
    np.testing.assert_allclose(est.coherence, (np.abs(pxy) ** 2 / (pxx * pyy))[keep], rtol=1e-9)


@pytest.mark.parametrize("name", ["safe", "bolt"])
def test_h1_matches_the_plant_where_coherent(recorded: Path, spec: SimpleNamespace,
                                             name: str) -> None:
    """Against the continuous plant where gamma2 > 0.9, not within 0.5 Hz of the resonance: there
    the chirp's Welch bias flattens the peak by up to 1.8 dB here with gamma2 still ~0.95 (see
    docs/frf-and-damage.md; tests/analysis/test_frf.py pins it)."""
    path = recorded / f"runs/{name}/L2-5N/rep01.h5"
    est = read_record(path, RunSettings()).estimate
    assert est is not None
    scenario = getattr(spec, name)
    fn_hz = np.sqrt(scenario.stiffness_n_per_m / scenario.mass_kg) / (2 * np.pi)
    good = (est.coherence > 0.9) & (np.abs(est.f_hz - fn_hz) > 0.5)
    assert np.count_nonzero(good) > 0.75 * good.size
    # the row's displacement is the end of the cycle over which its force was held: half a cycle
    # ahead of the force's midpoint
    exact = analytic_frf(scenario, est.f_hz) * np.exp(1j * np.pi * est.f_hz
                                                                  * spec.cycle_s)
    ratio = est.h[good] / exact[good]
    assert np.max(np.abs(20 * np.log10(np.abs(ratio)))) < 1.0
    assert np.max(np.abs(np.degrees(np.angle(ratio)))) < 10.0


@pytest.mark.parametrize(("how", "match"), [
    ("garbage", r"^unreadable run file: .*cannot open as HDF5"),
    ("truncated", r"^unreadable run file: "),
    ("nan", r"^NaNs: 10 non-finite samples in displacement_m \(rows 100-109\)$"),
    ("aborted", r"^aborted: force limit: 16 N > 15 N$"),
    ("incomplete", r"^incomplete$"),
    ("control", r"^control error: max deviation 5.00 dB > max_control_error_db = 3 dB$"),
    ("incoherent", r"^low coherence: mean 0\.\d+ over 1-7 Hz < min_coherence = 0.3$"),
    ("no_metadata", r"^no scenario/level_n in the run's metadata"),
    ("short", r"^no FRF: nperseg: expected 2 <= nperseg <= len\(x\) = 500, got 800$"),
])
def test_bad_runs_are_left_out_with_their_reason(recorded: Path, tmp_path: Path, spoil: object,
                                                 how: str, match: str) -> None:
    path = Path(shutil.copy(recorded / "runs/safe/L1-0.5N/rep02.h5", tmp_path / "run.h5"))
    spoil(path, how)  # type: ignore[operator]
    record = read_record(path, RunSettings(), tmp_path)
    assert not record.used and record.estimate is None
    assert record.reason is not None
    assert record.path == Path("run.h5")
    assert record.label.startswith("run.h5 (run ")
    assert re.search(match, record.reason), record.reason


def _craft(path: Path, how: str) -> None:
    """Write one crafted value into a run file (in place)."""
    import h5py

    with h5py.File(path, "r+") as f:
        text = f["start/config_yaml"][()].decode()
        if how == "repetition":
            f["start/metadata"].attrs["repetition"] = "x"
        elif how == "cycle_s":
            f["start"].attrs["cycle_s"] = "x"
        elif how == "config_number":
            del f["start/config_yaml"]
            f["start/config_yaml"] = 5
        elif how == "billion_laughs":  # 10^9 values through aliases: never expanded
            lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
            lines += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 9)]
            del f["start/config_yaml"]
            f["start/config_yaml"] = "\n".join(lines) + "\n"
        else:   # a YAML key replaced by another value, e.g. analysis=[1, 2]
            key, value = how.split("=")
            data = yaml.safe_load(text)
            section, _, leaf = key.partition(".")
            if leaf:
                data[section][leaf] = yaml.safe_load(value)
            else:
                data[section] = yaml.safe_load(value)
            del f["start/config_yaml"]
            f["start/config_yaml"] = yaml.safe_dump(data)


@pytest.mark.parametrize(("how", "match"), [
    ("repetition", r"^bad run metadata: metadata\.repetition: expected int, got 'x'$"),
    ("cycle_s", r"^bad run metadata: start\.cycle_s: expected a number > 0, got 'x'$"),
    ("analysis=[1, 2]", r"^bad run configuration: analysis: expected a mapping, got \[1, 2\]$"),
    ("chirp=[1]", r"^bad run configuration: chirp: expected a mapping, got \[1\]$"),
    ("analysis.band_hz=[a, b]", r"^bad run configuration: analysis\.band_hz: expected a finite "
                                r"number >= 0, got 'a'$"),
    ("analysis.confidence=2", r"^bad run configuration: analysis\.confidence: expected 0\.5 < "),
    ("reference=[safe]", r"^bad run configuration: reference: expected a scenario name"),
    ("chirp.f_stop_hz=ten", r"^bad run configuration: chirp\.f_stop_hz: expected a finite "),
    ("config_number", r"^unreadable run file: .*config_yaml: expected text, got int$"),
    ("billion_laughs", r"^bad run configuration: config_yaml: not YAML: config_yaml:\d+: .*alias"),
])
def test_a_crafted_run_file_is_left_out_with_the_reason(recorded: Path, tmp_path: Path, how: str,
                                                        match: str) -> None:
    path = Path(shutil.copy(recorded / "runs/safe/L1-0.5N/rep02.h5", tmp_path / "run.h5"))
    _craft(path, how)
    record = read_record(path, RunSettings(), tmp_path)
    assert not record.used and record.reason is not None
    assert re.search(match, record.reason), record.reason


def test_any_failure_of_one_run_leaves_that_run_out(recorded: Path, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import analysis.campaign_data

    def frf(*args: object, **kwargs: object) -> None:
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(analysis.campaign_data, "frf_with_coherence", frf)
    record = read_record(recorded / "runs/safe/L1-0.5N/rep02.h5", RunSettings(), recorded)
    assert record.reason == ("unreadable run file: ZeroDivisionError: float division by zero")
    assert record.path == Path("runs/safe/L1-0.5N/rep02.h5")


def test_limits_can_be_lifted(recorded: Path, tmp_path: Path, spoil: object) -> None:
    path = Path(shutil.copy(recorded / "runs/safe/L1-0.5N/rep02.h5", tmp_path / "run.h5"))
    spoil(path, "control")  # type: ignore[operator]
    assert read_record(path, RunSettings(max_control_error_db=float("inf"))).used
    spoil(path, "incoherent")  # type: ignore[operator]
    assert read_record(path, RunSettings(max_control_error_db=10.0, min_coherence=0.0)).used


def test_settings_override_the_campaign(recorded: Path) -> None:
    path = recorded / "runs/safe/L2-5N/rep01.h5"
    record = read_record(path, RunSettings(resolution_hz=0.5, band_hz=(2.0, 6.0),
                                           frf_band_hz=(1.0, 8.0), estimator="H2"))
    assert record.band_hz == (2.0, 6.0) and record.estimate is not None
    est = record.estimate
    assert (est.estimator, est.nperseg, est.f_hz[0], est.f_hz[-1]) == ("H2", 400, 1.0, 8.0)


def test_the_process_pool_gives_the_same_records(recorded: Path) -> None:
    serial, pooled = scan_campaign(recorded, workers=1), scan_campaign(recorded, workers=2)
    assert [r.run_id for r in serial.runs] == [r.run_id for r in pooled.runs]
    for a, b in zip(serial.runs, pooled.runs, strict=True):
        assert a.estimate is not None and b.estimate is not None
        np.testing.assert_array_equal(a.estimate.h, b.estimate.h)


def test_a_reader_process_that_dies_loses_its_file_only(recorded: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """A run file on which the reader's process dies (SIGSEGV, as a crash in the HDF5 library on
    a crafted file would; the pool's processes fork, so they inherit this patched reader) is
    left out with the reason; every other run is read as without the crash."""
    import faulthandler
    import os
    import signal as signals

    from analysis import campaign_data

    crash = "runs/safe/L2-5N/rep02.h5"
    original = campaign_data.read_run

    def dies_on_one(path: Path):
        if str(path).endswith(crash) and os.getpid() != parent:
            faulthandler.disable()  # pytest's: no dump of this child's stack in the log
            os.kill(os.getpid(), signals.SIGSEGV)
        return original(path)

    parent = os.getpid()
    expected = scan_campaign(recorded, workers=1)
    monkeypatch.setattr(campaign_data, "read_run", dies_on_one)
    data = scan_campaign(recorded, workers=2)
    assert [r.run_id for r in data.runs][:3] == [r.run_id for r in expected.runs][:3]
    (lost,) = [r for r in data.runs if r.reason and "died" in r.reason]
    assert str(lost.path) == crash and not lost.used
    assert lost.reason.startswith("unreadable run file: reading it, its process died")
    for a, b in zip(data.runs, expected.runs, strict=True):
        if a is not lost:
            assert (a.run_id, a.used) == (b.run_id, b.used)
            np.testing.assert_array_equal(a.estimate.h, b.estimate.h)


def test_aside_files_are_skipped_and_single_files_accepted(campaign_copy: Path,
                                                           spec: SimpleNamespace) -> None:
    aside = campaign_copy / "aside"
    aside.mkdir()
    shutil.copy(campaign_copy / "runs/safe/L1-0.5N/rep01.h5", aside / "safe_L1_rep01.x.h5")
    files = run_files(campaign_copy)
    assert len(files) == 2 * len(spec.levels_n) * spec.repetitions
    assert aside not in [f.parent for f in files]
    single = campaign_copy / "runs/safe/L1-0.5N/rep01.h5"
    assert run_files(single) == [single]
    assert scan_campaign(single).runs[0].path == Path("rep01.h5")


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"band_hz": (7.0, 1.0)}, r"band_hz: expected \(low, high\) with 0 <= low < high Hz, got"),
    ({"frf_band_hz": (-1.0, 1.0)}, r"frf_band_hz: expected \(low, high\)"),
    ({"resolution_hz": 0.0}, r"resolution_hz: expected > 0 Hz, got 0.0"),
    ({"max_control_error_db": -1.0}, r"max_control_error_db: expected >= 0 dB, got -1.0"),
    ({"min_coherence": 1.5}, r"min_coherence: expected 0 <= min_coherence <= 1, got 1.5"),
])
def test_bad_settings_name_the_parameter(kwargs: dict, match: str) -> None:
    with pytest.raises(CampaignDataError, match=match):
        RunSettings(**kwargs)


def test_folders_without_run_files_are_refused(tmp_path: Path) -> None:
    with pytest.raises(CampaignDataError,
                       match=r"data_dir: expected a run file or a folder of run files, got"):
        scan_campaign(tmp_path / "missing")
    with pytest.raises(CampaignDataError, match=r"data_dir: expected run files \(\*\.h5\) below"):
        scan_campaign(tmp_path)
