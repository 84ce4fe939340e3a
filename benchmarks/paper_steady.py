"""Noise-free prediction of the paper experiment's band errors from the steady states of the model.

The pantograph's hinges lumped into one joint on the frame (kinetic = the plant's total, static =
the plant's total static, no run-to-run scatter), as the paper's model (`sim.plant_linear.
joint_chain`, SI: reference 1 kg and 1 N/m, so rho is omega in rad/s and xbar is m/N); its periodic
steady states (`sim.sweep`) at every beta = F0 / Q0 of the campaign's levels on a grid over the
analysis band give the first harmonic of the driven mass per unit force, safe and damaged. Prints
JSON: per damage scenario and level, the band mean of |X_S - X_D| (m/N, Eq. 27; points that did
not converge left out) and the fraction of the period the contact sticks in the safe structure.

    python benchmarks/paper_steady.py [--points 25] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np
import yaml

from sim.plant import load_plant
from sim.plant_linear import joint_chain
from sim.sweep import sweep

ROOT = Path(__file__).resolve().parents[1]
LEVELS_N = (1.0, 3.0, 5.0, 7.0, 9.0, 11.0, 13.0)
BAND_HZ = (1.0, 7.0)


def one_joint_config(path: Path, folder: Path) -> Path:
    """The plant file with its joints lumped into one on the frame and no friction scatter."""
    spec = yaml.safe_load(path.read_text())
    joints = spec["structure"]["joints"]
    spec["structure"]["joints"] = [{"name": "hinges", "mass": "frame",
                                    "static_n": sum(j["static_n"] for j in joints),
                                    "kinetic_n": sum(j["kinetic_n"] for j in joints)}]
    spec["structure"]["friction_scatter"] = 0.0
    out = folder / "one-joint.yaml"
    out.write_text(yaml.safe_dump(spec))
    return out


def predict(path: Path, points: int, workers: int) -> dict:
    """Band errors per damage scenario and level from the one-joint steady states."""
    with tempfile.TemporaryDirectory() as tmp:
        config = load_plant(one_joint_config(path, Path(tmp)))
    f_hz = np.linspace(*BAND_HZ, points)
    harmonic, stuck, converged = {}, {}, {}
    for scenario in config.scenarios:
        chain, f0_n = joint_chain(config, scenario, reference_mass_kg=1.0,
                                  reference_stiffness_n_per_m=1.0)
        result = sweep(chain, 2 * np.pi * f_hz, [f0_n / q for q in LEVELS_N], workers=workers)
        harmonic[scenario] = np.abs(result.harmonic[:, :, chain.driven])
        stuck[scenario] = result.stuck_fraction
        converged[scenario] = float(result.converged.mean())
    rows = []
    for scenario in config.scenarios[1:]:
        for i, q in enumerate(LEVELS_N):
            diff = np.abs(harmonic[scenario][i] - harmonic["safe"][i])
            rows.append({"scenario": scenario, "level_n": q, "beta": f0_n / q,
                         "band_error_m_per_n": float(np.nanmean(diff)),
                         "safe_stuck_fraction": float(np.nanmean(stuck["safe"][i]))})
    return {"friction_kinetic_n": f0_n, "points": points, "converged": converged, "rows": rows}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=ROOT / "configs/plant/pantograph.yaml")
    parser.add_argument("--points", type=int, default=25)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    print(json.dumps(predict(args.config, args.points, args.workers), indent=1))


if __name__ == "__main__":
    main()
