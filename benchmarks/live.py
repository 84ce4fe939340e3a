"""Benchmark of the live view: what it costs the loop, and the memory it holds with no viewer.

    python benchmarks/live.py [--virtual-s 60] [--realtime-s 10]

Prints one JSON object:
- `virtual`: us per cycle of the loop (first to last stimulus step) in virtual time (linear fake,
  a chirp) with the recorder alone (the baseline, measured in the same run) and with the recorder
  and the live view streaming to a `rerun --save` hub; `added_us_per_cycle` is the difference:
  the view's cost in the loop (target, issue 6: <= 5 us). `rows_missed`: the rows the lossy view
  did not get (its child process streams slower than a virtual-time loop runs).
- `realtime`: two alternated pairs of paced 1 kHz runs without and with the live view: lateness
  (us) and rows streamed; the view must not move the lateness beyond the machine's own noise
  (the difference between the two baselines).
- `no_viewer`: peak resident memory (MB) of the view's child process over a virtual-time run whose
  hub stops 1 s into it (the child goes quiet within CHECK_S), against the same run with the hub
  kept: bounded means no larger.
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import threading
import time
from pathlib import Path

from rig.excitation import ChirpConfig, ControlConfig, Excitation
from rig.fakes import LinearBackend
from rig.live import LiveView, RunLabel
from rig.live_hub import HubOptions, LiveHub, free_port
from rig.loop import Limits, run_once
from rig.recorder import Recorder

LIMITS = Limits(max_force_n=100.0, max_displacement_m=1.0, max_drive_v=5.0,
                max_drive_slew_v_per_s=1e4)


def rss_mb() -> float:
    """Resident memory now, MB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 1e6


class ChildPeak(threading.Thread):
    """Samples the peak resident memory (MB) of a live view's child process."""

    def __init__(self, view: LiveView) -> None:
        super().__init__(daemon=True)
        self.view, self.peak_mb, self.done = view, 0.0, False

    def run(self) -> None:
        while not self.done:
            child = self.view._child
            if child is not None:
                try:
                    with open(f"/proc/{child.pid}/statm") as f:
                        mb = int(f.read().split()[1]) * resource.getpagesize() / 1e6
                    self.peak_mb = max(self.peak_mb, mb)
                except OSError:
                    pass
            time.sleep(0.05)


class TimedExcitation(Excitation):
    """The excitation, timing the loop from its first step to its last (the loop alone: not the
    sinks' begin and end)."""

    def step(self, force_n: float) -> float:
        now = time.perf_counter()
        if self.first_s is None:
            self.first_s = now
        self.last_s, self.steps = now, self.steps + 1
        return super().step(force_n)


def one_run(folder: Path, name: str, seconds: float, *, realtime: bool,
            view: LiveView | None) -> dict:
    """A chirp of `seconds` with the recorder (and `view`): the loop's time per cycle, lateness."""
    chirp = ChirpConfig(f_start_hz=0.5, f_stop_hz=10.0, duration_s=seconds, fade_in_s=1.0,
                        fade_out_s=0.2)
    stimulus = TimedExcitation(chirp, ControlConfig(), 1.0, 1e-3)
    stimulus.first_s, stimulus.last_s, stimulus.steps = None, 0.0, 0
    result = run_once(LinearBackend(keep_drives=False), stimulus,
                      Recorder(folder / f"{name}.h5", config_yaml="", metadata={}),
                      limits=LIMITS, realtime=realtime, ramp_s=0.1,
                      sinks=[view] if view is not None else [])
    lat = result.lateness
    loop_s = stimulus.last_s - (stimulus.first_s or stimulus.last_s)
    return {"us_per_cycle": 1e6 * loop_s / max(stimulus.steps - 1, 1), "cycles": result.cycles,
            "status": result.end_status, "lateness_p50_us": 1e6 * lat.p50_s,
            "lateness_p99_us": 1e6 * lat.p99_s, "lateness_max_us": 1e6 * lat.max_s,
            "rows_missed": view.missed if view else 0, "rows_streamed": view.rows if view else 0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--virtual-s", type=float, default=60.0)
    parser.add_argument("--realtime-s", type=float, default=10.0)
    args = parser.parse_args()
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        with LiveHub(HubOptions(rrd=folder / "bench.rrd", port=free_port())) as hub:
            target = hub.start("bench")
            assert target is not None

            def view(run_id: str) -> LiveView:
                return LiveView(target, RunLabel(run_id, 1, 1.0, args.virtual_s))

            base = one_run(folder, "v0", args.virtual_s, realtime=False, view=None)
            live = one_run(folder, "v1", args.virtual_s, realtime=False, view=view("v1"))
            out["virtual"] = {"baseline": base, "live": live, "added_us_per_cycle":
                              live["us_per_cycle"] - base["us_per_cycle"]}
            pairs = []
            for i in range(2):  # alternated: the machine's load drifts between runs
                rbase = one_run(folder, f"r0{i}", args.realtime_s, realtime=True, view=None)
                rlive = one_run(folder, f"r1{i}", args.realtime_s, realtime=True,
                                view=view(f"r1{i}"))
                pairs.append({"baseline": rbase, "live": rlive, "added_p99_lateness_us":
                              rlive["lateness_p99_us"] - rbase["lateness_p99_us"]})
            out["realtime"] = pairs
        out["rrd_mb"] = (folder / "bench.rrd").stat().st_size / 1e6
        # no viewer: the hub stops 1 s into the run; the child must go quiet, not buffer
        seconds = args.virtual_s * 5
        hub = LiveHub(HubOptions(rrd=folder / "gone.rrd", port=free_port()))
        target = hub.start("gone")
        assert target is not None
        timer = threading.Timer(1.0, hub.close)
        timer.start()
        orphan = LiveView(target, RunLabel("orphan", 1, 1.0, seconds))
        peak = ChildPeak(orphan)
        peak.start()
        orphan_run = one_run(folder, "m1", seconds, realtime=False, view=orphan)
        timer.join()
        peak.done = True
        peak.join()
        with LiveHub(HubOptions(rrd=folder / "kept.rrd", port=free_port())) as kept_hub:
            kept_target = kept_hub.start("kept")
            assert kept_target is not None
            kept = LiveView(kept_target, RunLabel("kept", 1, 1.0, seconds))
            kept_peak = ChildPeak(kept)
            kept_peak.start()
            one_run(folder, "m2", seconds, realtime=False, view=kept)
            kept_peak.done = True
            kept_peak.join()
        out["no_viewer"] = {"simulated_s": seconds, "rows": orphan_run["cycles"],
                            "child_peak_rss_mb_hub_gone_after_1s": peak.peak_mb,
                            "child_peak_rss_mb_hub_kept": kept_peak.peak_mb,
                            "parent_rss_mb": rss_mb()}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
