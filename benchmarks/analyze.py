"""`rig analyze` at paper scale: 3 scenarios x 7 levels x 15 repetitions of 100 s at 1 kHz.

Writes synthetic run files directly with h5py in the layout of docs/hdf5-format.md (3 channels:
force_n, displacement_m, chirp_freq_hz; an SDOF response to a 0-10 Hz chirp plus noise), then
times, in the same process:
- the analysis: `scan_campaign` on `--workers` processes + `analyze` + the HTML report + JSON;
- a baseline: the same files read serially with h5py and three direct scipy Welch/CSD calls each.
Prints JSON: wall seconds of both, their ratio, peak resident memory (this process and the largest
worker, MB), and whether the targets (<= 60 s, <= 2 GB) are met.

    python benchmarks/analyze.py [--reps 15] [--levels 7] [--seconds 100] [--workers 2]
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import yaml
from scipy import signal

from analysis.campaign_data import RunSettings, scan_campaign
from analysis.report import write_html, write_json
from analysis.study import analyze
from sim.schema.runfile import HDF5_LIBVER

FS_HZ = 1000.0
SCENARIOS = {"safe": 4.0e3, "bolt": 3.8e3, "damper": 4.0e3}   # stiffness, N/m
DAMPING = {"safe": 20.0, "bolt": 20.0, "damper": 12.0}         # N s/m
MASS_KG = 10.0


def _response(stiffness: float, damping: float, force: np.ndarray) -> np.ndarray:
    """Displacement of m x'' + c x' + k x = F (bilinear discretization), m."""
    b, a = signal.bilinear([1.0], [MASS_KG, damping, stiffness], fs=FS_HZ)
    return signal.lfilter(b, a, force)


def write_campaign(root: Path, levels: int, reps: int, seconds: float) -> int:
    """The synthetic campaign; returns the number of files."""
    n = int(seconds * FS_HZ)
    t = np.arange(n) / FS_HZ
    freq = 10.0 * t / seconds
    unit_force = np.sin(np.pi * 10.0 / seconds * t**2)
    config = yaml.safe_dump({"reference": "safe", "friction_force_n": 15.0,
                             "chirp": {"f_start_hz": 0.0, "f_stop_hz": 10.0},
                             "analysis": {"band_hz": [1.0, 7.0], "confidence": 0.997,
                                          "resolution_hz": 0.05}})
    rng = np.random.default_rng(0)
    count = 0
    for scenario, stiffness in SCENARIOS.items():
        unit_response = _response(stiffness, DAMPING[scenario], unit_force)
        for i, level in enumerate(np.linspace(1.0, 13.0, levels), start=1):
            for rep in range(1, reps + 1):
                force = level * unit_force + 5e-3 * rng.standard_normal(n)
                displacement = level * unit_response + 5e-5 * rng.standard_normal(n)
                path = root / "runs" / scenario / f"L{i}-{level:g}N" / f"rep{rep:02d}.h5"
                path.parent.mkdir(parents=True, exist_ok=True)
                _write_run(path, np.column_stack([force, displacement, freq]), config, {
                    "campaign": "paper-benchmark", "scenario": scenario,
                    "level_n": float(level), "level_index": i,
                    "repetition": rep, "run_id": f"{scenario}/L{i}-{level:g}N/rep{rep:02d}",
                    "friction_force_n": 15.0, "damaged": str(scenario != "safe").lower()})
                count += 1
    return count


def _write_run(path: Path, samples: np.ndarray, config: str, metadata: dict) -> None:
    with h5py.File(path, "w", libver=HDF5_LIBVER) as f:
        f.attrs["format"], f.attrs["format_version"] = "rig.run", 1
        start = f.create_group("start")
        start.attrs["cycle_s"], start.attrs["mode"] = 1.0 / FS_HZ, "virtual"
        start.create_dataset("config_yaml", data=config, dtype=h5py.string_dtype())
        meta = start.create_group("metadata")
        for key, value in metadata.items():
            meta.attrs[key] = value
        ds = f.create_dataset("samples", data=samples, chunks=(1024, 3), maxshape=(None, 3))
        ds.attrs["columns"] = ["force_n", "displacement_m", "chirp_freq_hz"]
        ds.attrs["units"] = ["N", "m", "Hz"]
        ds.attrs["descriptions"] = ["force", "displacement", "chirp frequency"]
        stop = f.create_group("stop")
        stop.attrs.create("status", np.bytes_(b"complete"), dtype="S16")
        stop.attrs.create("reason", np.bytes_(b""), dtype="S1024")
        stop.attrs["rows"] = stop.attrs["cycles"] = len(samples)
        stop.attrs["ramp_start_cycle"] = len(samples)
        stop.attrs["bad_cycles"] = stop.attrs["rows_dropped"] = stop.attrs["rows_not_recorded"] = 0
        stop.attrs["control_max_deviation_db"] = 0.2
        stop.attrs["control_rms_deviation_db"] = 0.05


def baseline(root: Path) -> float:
    """Serial h5py reads and three scipy calls per file, s."""
    start = time.perf_counter()
    opts = {"fs": FS_HZ, "nperseg": 20_000, "noverlap": 10_000}
    for path in sorted(root.rglob("*.h5")):
        with h5py.File(path, "r") as f:
            data = f["samples"][()]
        x, y = data[:, 0], data[:, 1]
        signal.welch(x, **opts)
        signal.welch(y, **opts)
        signal.csd(x, y, **opts)
    return time.perf_counter() - start


def campaign_parser(description: str) -> argparse.ArgumentParser:
    """Options of the synthetic paper campaign: levels, repetitions, chirp length (s), workers."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--levels", type=int, default=7)
    parser.add_argument("--reps", type=int, default=15)
    parser.add_argument("--seconds", type=float, default=100.0)
    parser.add_argument("--workers", type=int, default=2)
    return parser


def main() -> None:
    args = campaign_parser(__doc__.splitlines()[0]).parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "campaign"
        t0 = time.perf_counter()
        files = write_campaign(root, args.levels, args.reps, args.seconds)
        written_s = time.perf_counter() - t0
        base_s = baseline(root)
        t0 = time.perf_counter()
        data = scan_campaign(root, RunSettings(), workers=args.workers)
        scanned_s = time.perf_counter() - t0
        result = analyze(data)
        write_html(result, Path(tmp) / "report.html")
        write_json(result, Path(tmp) / "summary.json")
        total_s = time.perf_counter() - t0
    own_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    worker_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(json.dumps({
        "files": files, "seconds_per_run": args.seconds, "workers": args.workers,
        "write_files_s": round(written_s, 2), "baseline_serial_scipy_s": round(base_s, 2),
        "scan_s": round(scanned_s, 2), "analyze_total_s": round(total_s, 2),
        "ratio_to_baseline": round(total_s / base_s, 3),
        "peak_rss_main_mb": round(own_mb, 1), "peak_rss_worker_mb": round(worker_mb, 1),
        "detections": sum(d.detected for d in result.detections),
        "decisions": len(result.detections), "partial": result.partial,
        "meets_60_s": total_s <= 60.0, "meets_2_gb": own_mb + args.workers * worker_mb <= 2048,
    }, indent=2))


if __name__ == "__main__":
    main()
