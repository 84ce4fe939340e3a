"""analysis.modes: natural frequency and damping per resonance, against closed forms and the plant.

Closed forms: an SDOF (exact), a proportionally damped 2-DOF's receptance on the rig's FRF grid
and driven by the rig's chirp through Welch; the in-process simulated rig on a linear (jointless)
plant against `sim.plant_linear.modes`; the campaign of `conftest.py` through `rig analyze`'s JSON.
"""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.linalg import expm

from analysis.campaign_data import RunSettings, scan_campaign
from analysis.damage import combine_repetitions
from analysis.frf import FrfEstimate, frf_with_coherence, whole_record_frf
from analysis.modes import ModeFitError, find_resonances, fit_mode, fit_modes, level_modes
from analysis.report import render_html, summary
from analysis.study import analyze
from rig.campaign import Selection, run_campaign
from rig.config import load_campaign
from sim.plant import load_plant
from sim.plant_linear import modes as plant_modes

ROOT = Path(__file__).parents[2]
GRID_HZ = np.arange(1, 201) * 0.05          # the rig's Welch bins over a 0-10 Hz chirp
FS_HZ, CHIRP_S = 1000.0, 60.0               # the demo's sample rate and chirp


def sdof(f_hz: np.ndarray, m: float, k: float, c: float) -> np.ndarray:
    w = 2 * np.pi * f_hz
    return 1 / (k - m * w**2 + 1j * c * w)


def two_dof(zeta: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """M, K, C (Rayleigh, both modes damped `zeta`) of a frame (20 kg) on the ground and a head
    (35 kg, driven) on the frame, and its closed-form natural frequencies (Hz) and damping ratios:
    w^2 the roots of det(K - w^2 M) = 0, zeta_r = alpha / (2 w_r) + beta w_r / 2."""
    m1, m2, k1, k2 = 20.0, 35.0, 12000.0, 15000.0
    mass, stiffness = np.diag([m1, m2]), np.array([[k1 + k2, -k2], [-k2, k2]])
    b, c = -((k1 + k2) / m1 + k2 / m2), k1 * k2 / (m1 * m2)
    w = np.sqrt([(-b - math.sqrt(b * b - 4 * c)) / 2, (-b + math.sqrt(b * b - 4 * c)) / 2])
    alpha, beta = np.linalg.solve([[1 / (2 * w[0]), w[0] / 2], [1 / (2 * w[1]), w[1] / 2]],
                                  [zeta, zeta])
    damping = alpha * mass + beta * stiffness
    zetas = alpha / (2 * w) + beta * w / 2
    return mass, stiffness, damping, w / (2 * np.pi), zetas


def receptance(mass: np.ndarray, stiffness: np.ndarray, damping: np.ndarray,
               f_hz: np.ndarray) -> np.ndarray:
    """The head's driven-point receptance (m/N)."""
    w = 2 * np.pi * f_hz
    return np.array([np.linalg.solve(stiffness - wi**2 * mass + 1j * wi * damping, [0, 1])[1]
                     for wi in w])


def chirp_response(mass: np.ndarray, stiffness: np.ndarray, damping: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Force (1 N, 0-10 Hz linear chirp over CHIRP_S s) and the head's displacement (m), exact
    zero-order hold at FS_HZ."""
    minv = np.linalg.inv(mass)
    z = np.zeros((5, 5))
    z[:2, 2:4], z[2:4, :2], z[2:4, 2:4], z[2:4, 4] = np.eye(2), -minv @ stiffness, \
        -minv @ damping, minv[:, 1]
    step = expm(z / FS_HZ)
    t = np.arange(int(CHIRP_S * FS_HZ)) / FS_HZ
    force = np.sin(np.pi * 10.0 / CHIRP_S * t**2)
    state, y = np.zeros(5), np.empty_like(t)
    for i, f in enumerate(force):
        state[4] = f
        state = step @ state
        y[i] = state[1]
    return force, y


def test_a_noise_free_sdof_is_fitted_exactly() -> None:
    m, k, c = 10.0, 4000.0, 20.0
    (fit,) = fit_modes(GRID_HZ, sdof(GRID_HZ, m, k, c), (1.0, 7.0))
    assert fit.frequency_hz == pytest.approx(math.sqrt(k / m) / (2 * math.pi), rel=1e-10)
    assert fit.damping_ratio == pytest.approx(c / (2 * math.sqrt(k * m)), rel=1e-9)
    assert fit.misfit < 1e-10 and fit.peak_hz == pytest.approx(3.2)


def test_the_closed_form_two_dof_receptance_on_the_rigs_grid_to_1_percent() -> None:
    for zeta in (0.02, 0.05):
        mass, stiffness, damping, f_n, zetas = two_dof(zeta)
        fits = fit_modes(GRID_HZ, receptance(mass, stiffness, damping, GRID_HZ), (1.0, 7.0))
        assert [f.frequency_hz for f in fits] == pytest.approx(f_n, rel=1e-3)
        assert [f.damping_ratio for f in fits] == pytest.approx(zetas, rel=1e-2)


@pytest.mark.parametrize("power", [1, 2], ids=["mobility", "accelerance"])
def test_a_mobility_or_accelerance_has_the_receptance_s_modes(power: int) -> None:
    """(j w)^n x the closed-form 2-DOF receptance: the same poles, so the same modes (the
    residual terms of the fit take the extra zeros)."""
    mass, stiffness, damping, f_n, zetas = two_dof(0.05)
    h = (2j * np.pi * GRID_HZ) ** power * receptance(mass, stiffness, damping, GRID_HZ)
    fits = fit_modes(GRID_HZ, h, (1.0, 7.0))
    assert [f.frequency_hz for f in fits] == pytest.approx(f_n, rel=1e-3)
    assert [f.damping_ratio for f in fits] == pytest.approx(zetas, rel=2e-2)


@pytest.mark.parametrize("zeta", [0.05, 0.02])
def test_the_two_dof_under_the_chirp_whole_record_and_welch(zeta: float) -> None:
    """The whole record (one boxcar segment: the exact ratio of the Fourier transforms): both
    quantities to 1 % (measured: 0.05 % and 0.7 %). The rig's Welch (20 s Hann, half overlap):
    frequency to 1 %; the damping of the 2.0 Hz mode biased up (measured +36 % at 5 %, +117 % at
    2 %: its ring-down, 1 / (zeta w) = 1.6 s and 4 s, is cut by the segments; see
    docs/frf-and-damage.md, "Modal quantities"). `level_modes` finds the peaks on Welch and
    fits the whole record."""
    mass, stiffness, damping, f_n, zetas = two_dof(zeta)
    force, y = chirp_response(mass, stiffness, damping)
    whole = whole_record_frf(force, y, FS_HZ, band_hz=(0.05, 10.0))
    assert whole.f_hz[1] - whole.f_hz[0] == pytest.approx(1 / CHIRP_S)
    welch = frf_with_coherence(force, y, FS_HZ, band_hz=(0.05, 10.0))
    fits = fit_modes(welch.f_hz, welch.h, (1.0, 7.0), coherence=welch.coherence)
    assert [f.frequency_hz for f in fits] == pytest.approx(f_n, rel=1e-2)
    assert fits[0].damping_ratio / zetas[0] > 1.3
    level = combine_repetitions({"a": welch, "b": welch})
    rows = level_modes(level, [welch, welch], records=[whole, whole], scenario="safe",
                       level_n=1.0, beta=None, band_hz=(1.0, 7.0))
    assert [r.frf for r in rows] == ["whole-record"] * 2
    assert [r.frequency_hz for r in rows] == pytest.approx(f_n, rel=1e-3)
    assert [r.damping_ratio for r in rows] == pytest.approx(zetas, rel=1e-2)
    welch_rows = level_modes(level, [welch, welch], scenario="safe", level_n=1.0, beta=None,
                             band_hz=(1.0, 7.0))
    assert [r.frf for r in welch_rows] == ["welch"] * 2
    assert welch_rows[0].damping_ratio == pytest.approx(fits[0].damping_ratio)


def test_the_spread_is_the_std_of_the_repetitions_fits() -> None:
    zetas = (0.04, 0.05, 0.06)
    estimates = {f"r{i}": FrfEstimate(GRID_HZ, sdof(GRID_HZ, 10.0, 4000.0, 2 * z * 200.0),
                                      np.ones(GRID_HZ.size), "H1", 200, 100, "hann", 5, 1000.0)
                 for i, z in enumerate(zetas)}
    level = combine_repetitions(estimates)
    (row,) = level_modes(level, list(estimates.values()), scenario="safe", level_n=5.0,
                         beta=3.0, band_hz=(1.0, 7.0))
    assert row.damping_sigma == pytest.approx(np.std(zetas, ddof=1), rel=1e-6)
    assert row.frequency_sigma_hz == pytest.approx(0.0, abs=1e-9)
    assert row.repetitions == 3 and (row.scenario, row.level_n, row.beta) == ("safe", 5.0, 3.0)


def test_incoherent_peaks_and_bands_without_a_mode_are_not_fitted() -> None:
    h = sdof(GRID_HZ, 10.0, 4000.0, 20.0)
    h = h * (1 + 0.5 * np.isclose(GRID_HZ, 1.5))  # a 3.5 dB spike at 1.5 Hz
    coherence = np.where(np.abs(GRID_HZ - 1.5) < 0.3, 0.5, 0.99)
    assert [round(r.peak_hz, 2) for r in find_resonances(GRID_HZ, h, (1, 7))] == [1.5, 3.2]
    fits = fit_modes(GRID_HZ, h, (1, 7), coherence=coherence)
    assert [round(f.frequency_hz, 3) for f in fits] == [3.183]
    with pytest.raises(ModeFitError, match="fit_band_hz"):
        fit_mode(GRID_HZ, 1 / (1 + 1j * GRID_HZ), (1.0, 7.0))  # a first-order lag: no mode


@pytest.fixture(scope="module")
def linear_rig(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """The pantograph's exciter and sensors on the jointless 2-DOF of `two_dof`'s masses and
    springs with light dampers, two repetitions of the demo's chirp at 5 N on the simulated rig."""
    tmp = tmp_path_factory.mktemp("linear")
    spec = yaml.safe_load((ROOT / "configs/plant/pantograph.yaml").read_text())
    spec.pop("damage")
    spec["structure"] = {
        "masses": [{"name": "frame", "mass_kg": 20.0}, {"name": "head", "mass_kg": 35.0}],
        "elements": [{"name": "base", "between": ["frame", "ground"], "stiffness_n_per_m": 12000.0,
                      "damping_n_s_per_m": 60.0},
                     {"name": "arm", "between": ["head", "frame"], "stiffness_n_per_m": 15000.0,
                      "damping_n_s_per_m": 40.0}],
        "driven": "head"}
    (tmp / "plant.yaml").write_text(yaml.safe_dump(spec))
    (tmp / "linear.yaml").write_text(
        f"name: linear\nrig: {{backend: sim, plant: {tmp / 'plant.yaml'}, seed: 3}}\n"
        "scenarios: [{name: safe, damaged: false}]\nreference: safe\nlevels_n: [5]\n"
        "repetitions: 2\nchirp: {f_start_hz: 0, f_stop_hz: 10, duration_s: 60, fade_in_s: 3, "
        "fade_out_s: 1}\nlimits: {max_force_n: 60, max_displacement_m: 0.05, max_drive_v: 10, "
        "max_drive_slew_v_per_s: 2000}\nramp_s: 0.2\n")
    summaries = run_campaign(load_campaign(tmp / "linear.yaml"), out=tmp / "out",
                             selection=Selection(), resume=False, realtime=False,
                             confirm=lambda _: True, report=lambda _: None, workers=2)
    assert [s.status for s in summaries] == ["complete"] * 2
    return tmp, analyze(scan_campaign(tmp / "out", RunSettings(), workers=1))


@pytest.mark.slow
def test_the_simulated_rig_on_a_linear_plant_gives_its_modes(linear_rig) -> None:
    """Fitted on the whole records. Frequencies to 1 %. Damping: the light 2.7 % mode to 1 %
    (measured -0.04 %; Welch's segments gave +69 %); the 6.8 % mode, 11 % of the driven point's
    response, to 5 % (measured -3.6 %, misfit 0.037: the fit of either FRF moves by -7 % to +1 %
    with its band under the ambient noise)."""
    tmp, result = linear_rig
    expected = plant_modes(load_plant(tmp / "plant.yaml"), "safe")
    rows = result.modes
    assert [r.frf for r in rows] == ["whole-record"] * 2
    assert [r.frequency_hz for r in rows] == pytest.approx(expected.freq_hz, rel=1e-2)
    assert rows[0].damping_ratio == pytest.approx(expected.damping_ratio[0], rel=1e-2)
    assert rows[1].damping_ratio == pytest.approx(expected.damping_ratio[1], rel=5e-2)
    assert all(r.repetitions == 2 and r.frequency_sigma_hz < 0.01 for r in rows)


def test_the_json_and_the_report_of_a_campaign_have_the_modes(recorded: Path, spec) -> None:
    result = analyze(scan_campaign(recorded, RunSettings(), workers=1))
    rows = summary(result)["modes"]
    keys = {"scenario", "level_n", "beta", "frequency_hz", "damping_ratio", "frequency_sigma_hz",
            "damping_sigma", "method"}
    assert rows and all(keys <= set(r) for r in rows)
    at_5 = {r["scenario"]: r for r in rows if r["level_n"] == 5.0}
    scenario = spec.safe
    f_n = math.sqrt(scenario.stiffness_n_per_m / scenario.mass_kg) / (2 * math.pi)
    assert at_5["safe"]["frequency_hz"] == pytest.approx(f_n, rel=1e-2)
    assert at_5["safe"]["beta"] == pytest.approx(spec.friction_n / 5.0)
    assert at_5["safe"]["repetitions"] == spec.repetitions
    assert at_5["bolt"]["frequency_hz"] < at_5["safe"]["frequency_hz"]
    assert "Resonances in" in render_html(result)  # the modal trends figure
