"""`rig simulate` end to end on the paper's presets: JSON schema, key physics, files, bad input."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from rig.cli.app import app
from rig.cli.common import spread_values
from rig.cli.simulate import parse_grid
from rig.studies.grids import Span
from sim.model_config import load_model_file

PRESETS = Path(__file__).resolve().parents[2] / "configs" / "paper"
FIG2 = PRESETS / "fig2.yaml"
CONN1 = PRESETS / "connectivity-1.yaml"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run(*args: object):
    return CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "200"})


def flat(text: str) -> str:
    """Text without rich's box characters and line breaks, for matching messages."""
    return " ".join(text.replace("│", " ").split())


def ok_json(tmp_path: Path, *args: object) -> dict:
    out = tmp_path / "out.json"
    out.unlink(missing_ok=True)   # --json takes a new file only
    result = run(*args, "--json", out)
    assert result.exit_code == 0, result.output
    return json.loads(out.read_text())


# ----- the command line itself ------------------------------------------------------------------

def test_help_lists_the_commands():
    result = run("simulate", "--help")
    assert result.exit_code == 0
    for command in ("modal", "regimes", "transmissibility", "damage"):
        assert command in result.stdout


def test_cli_import_is_light():
    # `rig --help` stays fast because no group imports the physics at module level.
    code = ("import sys, rig.cli.app; "
            "print(sorted({'numpy', 'scipy', 'matplotlib'} & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(("args", "expected"), [
    (["--beta", "0.1", "1", "10", "cfg.yaml"], ["--beta", "0.1", "--beta", "1", "--beta", "10",
                                                "cfg.yaml"]),
    (["cfg.yaml", "--beta", "1e-3", "-2", ".5", "--dof", "1"],
     ["cfg.yaml", "--beta", "1e-3", "--beta", "-2", "--beta", ".5", "--dof", "1"]),
    (["--rho", "0.1:3:200", "--beta", "1"], ["--rho", "0.1:3:200", "--beta", "1"]),
    (["--rho", "abc", "2"], ["--rho", "abc", "--rho", "2"]),  # the first token is always a value
    (["--dof", "1", "2"], ["--dof", "1", "2"]),  # not a multi-value option
    (["--", "--beta", "1", "2"], ["--", "--beta", "1", "2"]),
])
def test_spread_values(args, expected):
    assert spread_values(args, {"--beta", "--rho"}) == expected


@pytest.mark.parametrize(("tokens", "expected"), [
    (None, None),
    (["0.5:2:31"], Span(0.5, 2.0, 31)),
    (["1", "0.5", "2e-1"], [1.0, 0.5, 0.2]),
])
def test_parse_grid(tokens, expected):
    assert parse_grid(tokens, "--rho") == expected


# ----- modal -------------------------------------------------------------------------------------

def test_modal_connectivity_1_reproduces_table_b1(tmp_path):
    data = ok_json(tmp_path, "simulate", "modal", CONN1)
    safe, damaged = data["safe"], data["damaged"]
    # Table B.1 (percent, printed to 2 digits): safe 3.8 / 5.8, damaged 3.8 / 5.7, xi* 0.52 / 0.48
    np.testing.assert_allclose(100 * np.array(safe["frictionless"]["damping_ratios"]), [3.8, 5.8],
                               atol=0.06)
    np.testing.assert_allclose(100 * np.array(damaged["frictionless"]["damping_ratios"])[[0, 2]],
                               [3.8, 5.7], atol=0.06)
    assert 100 * safe["fully_stuck"]["damping_ratios"][0] == pytest.approx(0.52, abs=0.006)
    assert 100 * damaged["fully_stuck"]["damping_ratios"][0] == pytest.approx(0.48, abs=0.006)
    # the damage-induced mode lies between the safe modes (Appendix B.1)
    low, high = safe["frictionless"]["frequencies"]
    assert low < damaged["frictionless"]["frequencies"][1] < high
    assert safe["frictionless"]["dofs"] == ["x1", "x2"]
    assert damaged["frictionless"]["dofs"] == ["x1", "x2", "x3"]
    assert safe["fully_stuck"]["dofs"] == ["x2"]


def test_modal_fig2_frequencies_and_shapes(tmp_path):
    data = ok_json(tmp_path, "simulate", "modal", FIG2)
    assert "damaged" not in data  # no damage scenario in the file
    lam, gamma = 4.0, 5.0
    s = gamma + lam + 1.0  # Eq. (9) x rho: Omega_1,2^2 = (s -/+ sqrt(s^2 - 4 gamma lam)) / 2 gamma
    closed = np.sqrt((s + np.array([-1.0, 1.0]) * np.sqrt(s**2 - 4 * gamma * lam)) / (2 * gamma))
    np.testing.assert_allclose(data["safe"]["frictionless"]["frequencies"], closed, rtol=1e-12)
    assert data["safe"]["fully_stuck"]["frequencies"] == pytest.approx([1.0], rel=1e-12)  # Eq. 10
    assert data["safe"]["fully_stuck"]["damping_ratios"] == pytest.approx([0.005], rel=1e-6)
    shapes = np.array(data["safe"]["frictionless"]["shapes"])
    mass = load_model_file(FIG2).safe.mass
    np.testing.assert_allclose(shapes.T @ mass @ shapes, np.eye(2), atol=1e-12)


def test_modal_csv_and_plot(tmp_path):
    result = run("simulate", "modal", CONN1, "--csv", tmp_path / "m.csv", "--plot",
                 tmp_path / "m.png")
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader((tmp_path / "m.csv").open()))
    assert [(r["system"], r["configuration"]) for r in rows].count(("damaged", "frictionless")) == 3
    assert rows[0].keys() >= {"frequency", "damping_ratio", "shape_x1", "shape_x3"}
    assert (tmp_path / "m.png").read_bytes()[:8] == PNG_SIGNATURE
    assert "3.77 %" in result.stdout  # the summary shows the first safe mode's damping


# ----- transmissibility --------------------------------------------------------------------------

OFF_RESONANCE = ["0.3", "0.9", "1.6", "2.2"]


def test_transmissibility_limits_and_schema(tmp_path):
    data = ok_json(tmp_path, "simulate", "transmissibility", FIG2, "--beta", "1e-4", "300",
                   "--rho", *OFF_RESONANCE)
    assert data["dof"] == 2 and data["label"] == "x2"
    assert data["rho"] == pytest.approx([float(r) for r in OFF_RESONANCE])
    small, large = data["curves"]
    assert set(small) >= {"beta", "magnitude", "phase_deg", "regime", "converged", "residual"}
    assert all(small["converged"]) and all(large["converged"])
    # beta -> 0: the frictionless FRF; beta > beta_lim (about 100): the fully-stuck FRF
    np.testing.assert_allclose(small["magnitude"], data["frictionless"]["magnitude"], rtol=2e-3)
    np.testing.assert_allclose(small["phase_deg"], data["frictionless"]["phase_deg"], atol=0.2)
    np.testing.assert_allclose(large["magnitude"], data["fully_stuck"]["magnitude"], rtol=1e-6)
    assert large["regime"] == ["stuck"] * 4
    assert set(small["regime"]) <= {"continuous"}


def test_transmissibility_contact_dof_is_zero_when_stuck(tmp_path):
    data = ok_json(tmp_path, "simulate", "transmissibility", FIG2, "--beta", "300", "--dof", "1",
                   "--rho", *OFF_RESONANCE)
    assert data["label"] == "x1"
    np.testing.assert_allclose(data["curves"][0]["magnitude"], 0.0, atol=1e-9)
    np.testing.assert_allclose(data["fully_stuck"]["magnitude"], 0.0, atol=0.0)


def test_transmissibility_csv_plot_and_summary(tmp_path):
    result = run("simulate", "transmissibility", FIG2, "--beta", "0.25", "4", "--rho",
                 "0.2:2.4:12", "--uniform", "--csv", tmp_path / "t.csv", "--plot",
                 tmp_path / "t.png")
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader((tmp_path / "t.csv").open()))
    assert len(rows) == 12
    assert {"rho", "frictionless_magnitude", "fully_stuck_magnitude", "beta=0.25_magnitude",
            "beta=4_regime", "beta=4_converged"} <= rows[0].keys()
    assert (tmp_path / "t.png").read_bytes()[:8] == PNG_SIGNATURE
    assert "beta 0.25:" in result.stdout and "beta 4:" in result.stdout


def test_transmissibility_of_the_damaged_system(tmp_path):
    data = ok_json(tmp_path, "simulate", "transmissibility", CONN1, "--system", "damaged",
                   "--dof", "3", "--beta", "300", "--rho", "0.5", "1.5")
    assert data["system"] == "damaged" and data["label"] == "x3"


# ----- damage -----------------------------------------------------------------------------------

def test_damage_schema_and_limits(tmp_path):
    data = ok_json(tmp_path, "simulate", "damage", CONN1, "--beta", "0", "1e-4", "1", "1000",
                   "--rho", "0.05:4:80", "--uniform")
    assert data["beta"] == [0.0, 1e-4, 1.0, 1000.0]
    assert len(data["error"]) == len(data["normalized_error"]) == 4
    assert data["frictionless"]["normalized_error"] == 1.0
    fully = data["fully_stuck"]
    frictionless = data["frictionless"]["error"]
    assert fully["normalized_error"] == pytest.approx(fully["error"] / frictionless)
    norm = data["normalized_error"]
    assert norm[0] == pytest.approx(1.0, rel=1e-9)  # beta = 0 is the frictionless system
    assert norm[1] == pytest.approx(1.0, abs=0.01)  # beta -> 0: the frictionless error
    assert norm[3] == pytest.approx(fully["normalized_error"], rel=1e-6)  # beyond beta_lim
    assert data["non_converged"] == [0, 0, 0, 0]
    assert data["band"] == pytest.approx([0.05, 4.0])
    assert data["units"]["error"] == "x k / Q0"


def test_damage_plot_csv_and_difference(tmp_path):
    result = run("simulate", "damage", CONN1, "--beta", "0.1", "10", "--rho", "0.05:4:40",
                 "--uniform", "--difference", "db", "--plot", tmp_path / "d.png", "--csv",
                 tmp_path / "d.csv")
    assert result.exit_code == 0, result.output
    rows = list(csv.DictReader((tmp_path / "d.csv").open()))
    assert [r["case"] for r in rows] == ["frictionless", "frictional", "frictional", "fully_stuck"]
    assert (tmp_path / "d.png").read_bytes()[:8] == PNG_SIGNATURE
    assert "|X_S - X_D| db" in result.stdout


# ----- contact on the driven mass: no fully-stuck system --------------------------------------

DEN_HARTOG = """\
name: den-hartog
physical:
  masses: [2.0]
  k: [800.0]
  c: [4.0]
  contact: 1
  driven: 1
  reference: {mass: 2.0, stiffness: 800.0}
damage:
  scale: [{element: 1, c_factor: 0.5}]
"""


def test_contact_on_the_driven_mass(tmp_path):
    path = tmp_path / "den-hartog.yaml"
    path.write_text(DEN_HARTOG)
    modal = ok_json(tmp_path, "simulate", "modal", path)
    assert modal["safe"]["fully_stuck"] is None
    assert modal["safe"]["frictionless"]["damping_ratios"] == pytest.approx([0.05])  # c/2sqrt(mk)
    curve = ok_json(tmp_path, "simulate", "transmissibility", path, "--beta", "0.1", "--rho",
                    "0.5", "2.0")
    assert curve["fully_stuck"] is None and all(curve["curves"][0]["converged"])
    damage = ok_json(tmp_path, "simulate", "damage", path, "--beta", "0", "--rho", "0.5:2:20")
    assert damage["fully_stuck"] is None
    assert damage["normalized_error"] == pytest.approx([1.0], rel=1e-9)


# ----- regimes ----------------------------------------------------------------------------------

def test_regimes_map_plot_and_paper_limits(tmp_path):
    out = tmp_path / "r.json"
    result = run("simulate", "regimes", FIG2, "--rho", "0.2:2.4:8", "--beta", "0.1:200:5",
                 "--json", out, "--plot", tmp_path / "r.png", "--csv", tmp_path / "r.csv")
    assert result.exit_code == 0, result.output
    data = json.loads(out.read_text())
    assert np.shape(data["regime"]) == (5, 8)
    assert data["beta"] == pytest.approx(np.geomspace(0.1, 200, 5))
    assert data["regime"][-1] == ["stuck"] * 8  # beta = 200 > beta_lim
    assert data["paper"]["beta_lim"] == pytest.approx(1 / (2 * 0.005 * np.sqrt(1 - 0.005**2)))
    assert data["linear"]["beta_lim"] == pytest.approx(100.0, rel=1e-3)
    assert (tmp_path / "r.png").read_bytes()[:8] == PNG_SIGNATURE
    assert len(list(csv.DictReader((tmp_path / "r.csv").open()))) == 40


def test_regimes_without_the_paper_closed_forms(tmp_path):
    # Eqs. (14)-(16) hold for configuration 1 with a unit stuck mode only: not for m2 = 1 + delta.
    data = ok_json(tmp_path, "simulate", "regimes", CONN1, "--rho", "0.5", "1.5", "--beta", "1")
    assert data["paper"] is None
    assert data["linear"]["beta_lim"] > 0


# ----- bad input --------------------------------------------------------------------------------

@pytest.fixture
def bad_files(tmp_path):
    (tmp_path / "broken.yaml").write_text("name: [x\n")
    (tmp_path / "unknown.yaml").write_text(FIG2.read_text() + "  damping: 3\n")
    return tmp_path


@pytest.mark.parametrize(("args", "needle"), [
    (["modal", "{tmp}/broken.yaml"], "broken.yaml:2: invalid YAML"),
    (["modal", "{tmp}/unknown.yaml"], "unknown.yaml:18: groups.damping: unknown key"),
    (["modal", "{tmp}/missing.yaml"], "missing.yaml: cannot read"),
    (["transmissibility", FIG2, "--rho", ""], "'--rho': expected numbers"),
    (["transmissibility", FIG2, "--rho", "-1", "0.5"], "rho: expected finite values > 0"),
    (["transmissibility", FIG2, "--rho", "0:2:10"], "rho: expected START > 0, got 0"),
    (["transmissibility", FIG2, "--rho", "1:0.5:10"], "rho: expected STOP > START"),
    (["transmissibility", FIG2, "--rho", "0.1:2:0"], "rho: expected N >= 2 points, got 0"),
    (["transmissibility", FIG2, "--rho", "0.1:2"], "'--rho': expected one START:STOP:N"),
    (["transmissibility", FIG2, "--rho", "0.1:2:x"], "'--rho': expected START:STOP:N with"),
    (["transmissibility", FIG2, "--beta", "-1"], "beta: expected finite values >= 0"),
    (["transmissibility", FIG2, "--dof", "3"], "dof: expected a DOF in 1..2 (x1, x2), got 3"),
    (["transmissibility", FIG2, "--dof", "0"], "dof: expected a DOF in 1..2"),
    (["transmissibility", FIG2, "--system", "broken"], "system: expected 'safe' or 'damaged'"),
    (["transmissibility", FIG2, "--system", "damaged"], "damage: expected a model with a damage"),
    (["damage", FIG2], "damage: expected a model with a damage scenario, got none"),
    (["damage", CONN1, "--difference", "phase"], "difference: expected one of"),
    (["damage", CONN1, "--rho", "0.1:2:5", "--band", "0", "3"], "band: expected rho_i < rho_f"),
    (["modal", FIG2, "--plot", "{tmp}/figure.txt"], "'--plot': expected a file name ending in"),
])
def test_bad_input_exits_2_naming_the_key(bad_files, args, needle):
    result = run("simulate", *[str(a).replace("{tmp}", str(bad_files)) for a in args])
    assert result.exit_code == 2, result.output
    assert needle.replace("{tmp}", str(bad_files)) in flat(result.stderr)
    assert "Traceback" not in result.output


def test_every_config_problem_is_printed(tmp_path):
    path = tmp_path / "two.yaml"
    path.write_text("name: two\ngroups:\n  lambda: -1\n  gamma: 5\n  alpha: 0\n  xi_star: 0.005\n"
                    "  bogus: 3\n")
    result = run("simulate", "modal", path)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert lines == [f"{path}:3: groups.lambda: Input should be greater than or equal to 0 "
                     f"(got -1)", f"{path}:7: groups.bogus: unknown key (got 3)"]


def test_a_foreign_value_error_is_a_bug_not_bad_input(monkeypatch):
    import rig.studies.simulate

    def broken(model):
        raise ValueError("operands could not be broadcast")  # what numpy raises

    monkeypatch.setattr(rig.studies.simulate, "modal_study", broken)
    result = run("simulate", "modal", FIG2)
    assert result.exit_code == 1
    assert isinstance(result.exception, ValueError)


@pytest.mark.parametrize("option, name", [("--json", "r.json"), ("--csv", "r.csv"),
                                          ("--plot", "r.png")])
def test_an_existing_output_file_is_refused_not_overwritten(tmp_path, option, name):
    # one rule for every output-file option, as --uff and --rrd had: a new file only
    existing = tmp_path / name
    existing.write_text("another result\n")
    result = run("simulate", "modal", FIG2, option, existing)
    assert result.exit_code == 2
    assert f"error: {option}: expected a new file, got existing {existing}" in result.output
    assert existing.read_text() == "another result\n"
