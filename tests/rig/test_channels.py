"""The channel table on the acquisition side: validated against the plant with FILE:LINE errors,
measured by the simulated rig where it says, recorded whole in every run file, its levels acted
on by the loop, its calibrations checked (`sim.schema.channels`, `sim.channel_sensors`,
`rig.loop.channel_levels`)."""

from __future__ import annotations

import datetime
import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from analysis.campaign_data import scan_campaign
from analysis.dataset import read_run
from rig.backends.sim import SimBackend
from rig.campaign import Selection, run_campaign
from rig.cli.app import app
from rig.cli.common import EXIT_INPUT
from rig.config import load_campaign
from sim.plant_config import load_plant
from sim.schema.channels import Channel, table_from_json
from sim.schema.configfile import ConfigError

ROOT = Path(__file__).resolve().parents[2]
PANTOGRAPH = ROOT / "configs/plant/pantograph.yaml"

FORCE = ("  - {name: force, quantity: force, unit: N, node: pan-head, input: load_cell, "
         "reference: true,\n     sensor: {make: HBM, model: U9C, serial: '201934'},\n"
         "     sensitivity: {value: 1.0, unit: mV/V},\n"
         "     calibration: {date: 2026-03-02, due: 2099-03-02}}\n")
TIP = ("  - {name: tip, quantity: acceleration, unit: m/s^2, node: bar-vertical, input: model,\n"
       "     sensor: {make: PCB, model: 352C33, serial: LW260119}, noise: 0.002,\n"
       "     sensitivity: {value: 10.2, unit: mV/(m/s^2)}}\n")


def channels_campaign(sim_campaign, rows: str, name: str = "chan", **kw) -> Path:
    """The campaign of the `sim_campaign` fixture (tests/rig/conftest.py) with `rows` as its
    channel table."""
    path = sim_campaign(name, seed=3, duration_s=kw.pop("duration_s", 6), **kw)
    path.write_text(path.read_text() + "channels:\n" + rows)
    return path


@pytest.mark.parametrize("rows, key, message", [
    (FORCE + FORCE.replace("reference: true", "reference: false"), "channels[1].name",
     "duplicate channel name"),
    (TIP, "channels", "expected exactly one reference force channel"),
    (FORCE + FORCE.replace("name: force", "name: f2"), "channels[1].reference",
     "expected exactly one reference force channel"),
    (FORCE + TIP.replace("bar-vertical", "roof"), "channels[1].node",
     "expected a node of the plant 'pantograph'"),
    (FORCE + TIP.replace("unit: m/s^2", "unit: mm"), "channels[1].unit",
     "expected a unit of acceleration"),
    (FORCE + TIP.replace("value: 10.2", "value: 0"), "channels[1].sensitivity.value",
     "greater than 0"),
    (FORCE + TIP.replace(", unit: mV/(m/s^2)", ""), "channels[1].sensitivity.unit",
     "Field required"),
    (FORCE + TIP.replace("noise: 0.002", "warning: 5, abort: 2"), "channels[1].abort",
     "expected an abort level >= the warning level 5 m/s^2"),
    (FORCE + TIP.replace("input: model", "input: encoder"), "channels[1].node",
     "the encoder is at the driven mass 'pan-head'"),
    (FORCE + TIP.replace("noise: 0.002", "warning: 1,\n     abort: {curve: [[0, 5], [6, 0.5]]}"),
     "channels[1].abort", "expected an abort level >= the warning level 1 m/s^2 at 6 Hz"),
    (FORCE + TIP.replace("noise: 0.002", "abort: {curve: [[0, 5],\n       [0, 6]]}"),
     "channels[1].abort.curve[1][0]", "expected frequencies in ascending order (after 0 Hz)"),
    (FORCE + TIP.replace("noise: 0.002", "abort: {curve: [[0, 5]]}"), "channels[1].abort.curve",
     "at least 2 items"),
])
def test_a_bad_table_is_refused_naming_file_line_and_key(sim_campaign, rows: str, key: str,
                                                         message: str) -> None:
    path = channels_campaign(sim_campaign, rows)
    with pytest.raises(ConfigError) as info:
        load_campaign(path)
    text = "\n".join(info.value.problems)
    found = re.search(rf"{re.escape(str(path))}:(\d+): {re.escape(key)}: [^\n]*"
                      rf"{re.escape(message)}", text)
    assert found, text
    assert int(found.group(1)) > 1  # the line of the channel, not the file's first


def _backend(channels: list[Channel], scenario: str = "bolt-removed") -> SimBackend:
    backend = SimBackend(load_plant(PANTOGRAPH), scenario, seed=5, channels=channels)
    backend.open()
    return backend


def test_model_sensors_read_the_plants_state_at_their_node() -> None:
    """Noise-free displacement, velocity and acceleration at the bar's tip equal the plant's own
    state (the acceleration: the velocity's change over the cycle / the cycle), and the tip's
    displacement differs from the pan head's once the bolt is out."""
    kinds = ("displacement", "velocity", "acceleration")
    units = {"displacement": "m", "velocity": "m/s", "acceleration": "m/s^2"}
    table = [Channel(name="force", quantity="force", unit="N", node="pan-head",
                     input="load_cell", reference=True)]
    table += [Channel(name=k, quantity=k, unit=units[k], node="bar-vertical") for k in kinds]
    backend = _backend(table)
    plant = backend.plant
    tip = plant.labels.index("bar-vertical")
    rng = np.random.default_rng(0)
    v_before = plant.state_of(tip)[1]
    for _ in range(2000):
        sample = backend.exchange(float(rng.normal(0, 1.0)))
        x, v = plant.state_of(tip)
        assert sample.responses == pytest.approx([x, v, (v - v_before) / plant.cycle_s],
                                                 rel=1e-12, abs=1e-15)
        v_before = v
    head = plant.state_of(plant.labels.index("pan-head"))[0]
    assert abs(sample.responses[0] - head) > 1e-6


def test_a_member_bolted_in_this_scenario_moves_with_its_mass() -> None:
    table = [Channel(name="force", quantity="force", unit="N", node="pan-head",
                     input="load_cell", reference=True),
             Channel(name="tip", quantity="displacement", unit="m", node="bar-vertical")]
    backend = _backend(table, "safe")
    for _ in range(500):
        sample = backend.exchange(1.0)
    head = backend.plant.state_of(backend.plant.labels.index("pan-head"))[0]
    assert sample.responses == [head] and "bar-vertical" not in backend.plant.labels


def test_noise_and_resolution_are_the_sensors_in_its_unit() -> None:
    """At rest (0 V): the reading is the noise alone, RMS as given (mm/s), on the grid of the
    resolution."""
    table = [Channel(name="force", quantity="force", unit="N", node="pan-head",
                     input="load_cell", reference=True),
             Channel(name="v", quantity="velocity", unit="mm/s", node="frame", noise=0.5,
                     resolution=0.01)]
    backend = _backend(table, "safe")
    values = np.array([backend.exchange(0.0).responses[0] for _ in range(20000)])
    assert np.std(values) == pytest.approx(0.5e-3, rel=0.03)
    steps = values / 1e-5
    assert np.allclose(steps, np.round(steps), atol=1e-6)


def _run(sim_campaign, tmp_path: Path, rows: str, **kw) -> tuple[list, Path]:
    campaign = load_campaign(channels_campaign(sim_campaign, rows, **kw))
    summaries = run_campaign(campaign, out=tmp_path / "out", selection=Selection(), resume=False,
                             realtime=False, confirm=lambda _: True, report=lambda _: None,
                             workers=1)
    return summaries, tmp_path / "out/runs/bolt-removed/L1-5N/rep01.h5"


def test_the_run_file_holds_the_table_and_a_column_per_channel(sim_campaign,
                                                              tmp_path: Path) -> None:
    summaries, path = _run(sim_campaign, tmp_path, FORCE + TIP,
                           scenarios=("safe", "bolt-removed"))
    assert [s.status for s in summaries] == ["complete"] * 2
    with h5py.File(path, "r") as f:
        assert f.attrs["format_version"] == 2
        table = table_from_json(f["start/channels"][()].decode())
        rows = json.loads(f["start/channels"][()].decode())
        columns = list(f["samples"].attrs["columns"])
        units = list(f["samples"].attrs["units"])
        tip = f["samples"][:, columns.index("ch_tip")]
    assert [c.name for c in table] == ["force", "tip"]
    assert table[0].sensor.serial == "201934" and table[0].sensitivity.unit == "mV/V"
    assert table[0].calibration.due == datetime.date(2099, 3, 2)
    assert table[1].sensor.serial == "LW260119" and table[1].sensitivity.value == 10.2
    assert [r["column"] for r in rows] == ["force_n", "ch_tip"] and rows[1]["si_unit"] == "m/s^2"
    assert units[columns.index("ch_tip")] == "m/s^2" and np.all(np.isfinite(tip))
    assert np.std(tip) > 0.002  # the bar's own motion, not the noise alone


def test_a_channels_abort_level_ends_the_run_naming_it_and_a_warning_is_recorded(
        sim_campaign, tmp_path: Path) -> None:
    rows = FORCE.replace("}}\n", "}, warning: 2.0}\n") + TIP.replace(
        "noise: 0.002", "noise: 0.002, warning: 0.05, abort: 0.5")
    summaries, path = _run(sim_campaign, tmp_path, rows, scenarios=("safe", "bolt-removed"),
                           duration_s=20)
    (loose,) = [s for s in summaries if s.run_id.startswith("bolt-removed")]
    assert loose.status.startswith("aborted: channel tip abort level: |tip| = ")
    assert "m/s^2 > abort = 0.5 m/s^2" in loose.status
    with h5py.File(path, "r") as f:
        stop = dict(f["stop"].attrs)
        drive = f["samples"][:, list(f["samples"].attrs["columns"]).index("drive_v")]
    assert stop["cause"] == b"limit" and drive[-1] == pytest.approx(0.0, abs=1e-12)
    warnings = stop["channel_warnings"].decode()
    assert re.search(r"force: \d+ cycle\(s\) over the warning level 2 N \(peak [\d.]+ N\)",
                     warnings), warnings
    assert "tip: " in warnings


ABORT_CURVE = ((0.0, 5.0), (5.0, 5.0), (6.0, 0.4), (10.0, 0.4))  # m/s^2 over the chirp's Hz


def _curve_at(curve: tuple[tuple[float, float], ...], f_hz: np.ndarray) -> np.ndarray:
    f, level = np.array(curve).T
    return np.interp(f_hz, f, level)


def test_an_abort_curve_over_frequency_passes_the_resonance_and_ends_the_run_above_it(
        sim_campaign, tmp_path: Path) -> None:
    """The loose bar's tip (about 2 m/s^2 at its 4 Hz resonance, 0.6 m/s^2 at 3 Hz) against an
    abort curve of 5 m/s^2 up to 5 Hz falling to 0.4 m/s^2 at 6 Hz: a 0.4 m/s^2 level would end
    the run at 3 Hz, the curve ends it where the tip first passes it, above 5 Hz, and names the
    frequency; the warning curve counts the cycles past it."""
    points = ", ".join(f"[{f:g}, {a:g}]" for f, a in ABORT_CURVE)
    rows = FORCE + TIP.replace("noise: 0.002", "noise: 0.002,\n     warning: {curve: [[0, 0.8], "
                               f"[5, 0.3], [10, 0.3]]}},\n     abort: {{curve: [{points}]}}")
    summaries, path = _run(sim_campaign, tmp_path, rows, scenarios=("safe", "bolt-removed"),
                           duration_s=20)
    (loose,) = [s for s in summaries if s.run_id.startswith("bolt-removed")]
    found = re.fullmatch(r"aborted: channel tip abort level: \|tip\| = ([\d.]+) m/s\^2 > "
                         r"abort = ([\d.]+) m/s\^2 at ([\d.]+) Hz", loose.status)
    assert found, loose.status
    run = read_run(path)
    f_hz, tip = run.column("chirp_freq_hz"), np.abs(run.column("ch_tip"))
    past = np.flatnonzero(tip > _curve_at(ABORT_CURVE, f_hz))
    assert len(past) and run.stop["ramp_start_cycle"] == past[0] + 1  # the first cycle past it
    assert float(found.group(3)) == pytest.approx(f_hz[past[0]], abs=5e-3)
    assert float(found.group(2)) == pytest.approx(_curve_at(ABORT_CURVE, f_hz[past[0]]),
                                                  rel=1e-3)
    assert 5.0 < f_hz[past[0]] < 6.5
    assert np.any(tip[:past[0]] > 0.4), "a constant 0.4 m/s^2 would have ended it earlier"
    assert re.search(r"tip: \d+ cycle\(s\) over the warning curve \(peak [\d.]+ m/s\^2\)",
                     run.stop["channel_warnings"])
    # the table with its curves, back from the run file as `rig analyze` reads it (hashable: the
    # analysis counts the runs' tables)
    assert run.channels[1].abort.curve == ABORT_CURVE and len({*run.channels}) == 2
    data = scan_campaign(tmp_path / "out", workers=1)
    assert [r.channels[1].abort.at(5.5) for r in data.runs] == pytest.approx([2.7, 2.7])


def test_a_calibration_past_due_warns_and_strict_refuses(sim_campaign, tmp_path: Path) -> None:
    path = channels_campaign(sim_campaign, FORCE.replace("due: 2099-03-02", "due: 2026-04-01"),
                             name="late")
    runner = CliRunner()
    strict = runner.invoke(app, ["acquire", str(path), "--yes", "--no-view", "--strict",
                                 "--out", str(tmp_path / "strict")])
    assert strict.exit_code == EXIT_INPUT, strict.output
    assert re.search(rf"{re.escape(str(path))}:\d+: channels\[0\]\.calibration\.due: channel "
                     r"'force' \(HBM U9C #201934\) was due for calibration \d+ day\(s\) ago "
                     r"\(got '2026-04-01'\) \(--strict\)", strict.stderr), strict.stderr
    assert not (tmp_path / "strict").exists()
    warned = runner.invoke(app, ["acquire", str(path), "--yes", "--no-view", "--out",
                                 str(tmp_path / "warned")])
    assert warned.exit_code == 0, warned.output
    assert "warning: " in warned.stderr and "was due for calibration" in warned.stderr


def test_a_campaign_without_a_table_records_the_default_one(sim_campaign,
                                                            tmp_path: Path) -> None:
    campaign = load_campaign(sim_campaign("plain", seed=1, duration_s=4))
    run_campaign(campaign, out=tmp_path / "out", selection=Selection(), resume=False,
                 realtime=False, confirm=lambda _: True, report=lambda _: None, workers=1)
    with h5py.File(tmp_path / "out/runs/safe/L1-5N/rep01.h5", "r") as f:
        table = table_from_json(f["start/channels"][()].decode())
    assert [(c.name, c.input, c.node) for c in table] == [
        ("force", "load_cell", "pan-head"), ("displacement", "encoder", "pan-head")]
