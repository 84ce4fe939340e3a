"""What `rig analyze`'s analysis costs per response channel: the same synthetic campaign (fake SDOF
plant, `rig.testing.campaign`: 2 scenarios, 1 level, 4 repetitions of a 40 s chirp at 200 Hz)
with 1, 2 and 4 response channels, scanned (one worker) and analysed; prints JSON with the
seconds of each (best of 3) and the seconds per channel. Run: `.venv/bin/python
benchmarks/analyze_channels.py`."""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from analysis.campaign_data import scan_campaign
from analysis.study import analyze
from rig.stimulus.excitation import ChirpConfig
from rig.testing.campaign import FakeResponse, FakeScenario, record_campaign

CHIRP = ChirpConfig(f_start_hz=0.0, f_stop_hz=10.0, duration_s=40.0, fade_in_s=1.0,
                    fade_out_s=1.0)
EXTRA = tuple(FakeResponse(f"n{i}", node=f"n{i}", stiffness_n_per_m=3000.0 + 1000.0 * i,
                           noise=1e-4) for i in range(3))


def seconds(root: Path) -> float:
    """The best of 3 of scanning and analysing the campaign at `root`, s."""
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        analyze(scan_campaign(root, workers=1))
        best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for extra in (0, 1, 3):
            responses = EXTRA[:extra]
            root = Path(tmp) / f"c{extra}"
            record_campaign(root, [FakeScenario("safe", damaged=False, responses=responses),
                                   FakeScenario("bolt", stiffness_n_per_m=3880.0, damaged=True,
                                                responses=responses)],
                            [5.0], 4, cycle_s=5e-3, chirp=CHIRP, noise=(5e-3, 1e-4),
                            analysis={"band_hz": [1.0, 7.0], "resolution_hz": 0.25})
            s = seconds(root)
            rows.append({"channels": 1 + extra, "seconds": round(s, 4),
                         "seconds_per_channel": round(s / (1 + extra), 4)})
    base = rows[0]["seconds"]
    for row in rows:
        row["ratio_to_1_channel"] = round(row["seconds"] / base, 3)
    print(json.dumps({"runs": 8, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
