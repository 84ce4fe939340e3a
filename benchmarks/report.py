"""The HTML report of `rig analyze` at paper scale: 3 scenarios x 7 levels x 15 repetitions.

Writes the synthetic campaign of `benchmarks/analyze.py` (315 run files of 100 s at 1 kHz, the
paper's 0.05 Hz grid), analyses it once, then writes `report.html` `--repeat` times and prints
JSON: the seconds of each write (min and median), the file's size (MB), its plotly.js share, and
whether the targets (< 10 s, < 10 MB) are met.

    python benchmarks/report.py [--reps 15] [--levels 7] [--seconds 100] [--repeat 3] [--keep DIR]
"""

from __future__ import annotations

import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from analyze import campaign_parser, write_campaign  # benchmarks/analyze.py: the paper campaign
from plotly.offline import get_plotlyjs

from analysis.campaign_data import RunSettings, scan_campaign
from analysis.report import write_html
from analysis.study import analyze


def main() -> None:
    parser = campaign_parser(__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--keep", type=Path, help="copy the report here (to look at it)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "campaign"
        files = write_campaign(root, args.levels, args.reps, args.seconds)
        result = analyze(scan_campaign(root, RunSettings(), workers=args.workers))
        report = Path(tmp) / "report.html"
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            write_html(result, report)
            times.append(time.perf_counter() - t0)
        size_mb = report.stat().st_size / 1e6
        if args.keep is not None:
            args.keep.mkdir(parents=True, exist_ok=True)
            shutil.copy(report, args.keep / "report.html")
    print(json.dumps({
        "files": files, "levels": sum(len(v) for v in result.levels.values()),
        "report_write_s_min": round(min(times), 3),
        "report_write_s_median": round(statistics.median(times), 3),
        "report_mb": round(size_mb, 2), "plotly_js_mb": round(len(get_plotlyjs()) / 1e6, 2),
        "meets_10_s": max(times) < 10.0, "meets_10_mb": size_mb < 10.0,
    }, indent=2))


if __name__ == "__main__":
    main()
