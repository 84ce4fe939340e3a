"""Where the pantograph's frame can break free, per excitation level: why the damper hides.

The hydraulic damper acts on the frame; it changes the pan head's FRF only while the frame slides.
With the frame held by its base hinges (knee free, its hinge slipping), the linear structure passes
the pan head's force Q0 to the frame through the lower arm with the transmissibility
T(f) = |(k_la + i w c_la) x_knee / Q0| (`sim.linear` on the plant's `Structure`); the frame can
break free only where Q0 T(f) exceeds the base hinges' static level. Prints JSON: per level Q0 (N),
the band (Hz) where it can, and T at the frictionless dominant mode (the damper's mode).

    python benchmarks/paper_frame_slip.py [--config configs/plant/pantograph.yaml]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from sim import linear
from sim.model import Chain
from sim.plant import load_plant
from sim.plant_linear import modes

ROOT = Path(__file__).resolve().parents[1]
LEVELS_N = (1, 3, 5, 7, 9, 11, 13)


def frame_slip(path: Path) -> dict:
    """Transmissibility to the held frame and the band where each level can break it free."""
    config = load_plant(path)
    structure = config.structure_for("safe")
    mass, stiffness, damping = structure.matrices()
    labels = list(structure.labels)
    frame, knee = labels.index("frame"), labels.index("knee")
    keep = np.array([i for i in range(len(labels)) if i != frame])
    sub = np.ix_(keep, keep)
    chain = Chain(mass[sub], stiffness[sub], damping[sub],
                  driven=int(np.flatnonzero(keep == config.driven)[0]))
    lower_arm = next(e for e in config.structure.elements if e.name == "lower-arm")
    f_hz = np.linspace(0.5, 8.0, 1501)
    omega = 2 * np.pi * f_hz
    x_knee = linear.frf(chain, omega)[:, int(np.flatnonzero(keep == knee)[0])]
    t = np.abs((lower_arm.stiffness_n_per_m + 1j * omega * lower_arm.damping_n_s_per_m) * x_knee)
    static_n = sum(j.static_n for j in config.joints() if j.mass == frame)
    dominant_hz = float(modes(config, "safe").freq_hz[0])
    out = {"frame_static_n": static_n, "dominant_mode_hz": round(dominant_hz, 3),
           "transmissibility_at_dominant": round(float(np.interp(dominant_hz, f_hz, t)), 3),
           "peak_transmissibility": round(float(t.max()), 2),
           "peak_hz": round(float(f_hz[t.argmax()]), 3), "levels": []}
    for q in LEVELS_N:
        free = f_hz[q * t > static_n]
        out["levels"].append({"level_n": q, "frame_can_slip_hz": (
            [round(float(free.min()), 2), round(float(free.max()), 2)] if free.size else None)})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=ROOT / "configs/plant/pantograph.yaml")
    print(json.dumps(frame_slip(parser.parse_args().config), indent=1))


if __name__ == "__main__":
    main()
