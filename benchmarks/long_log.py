#!/usr/bin/env python3
"""A 10-minute two-finger log at 1 kHz per stream: time and peak memory of ``tactloc localize``.

Usage::

    python benchmarks/long_log.py [--minutes 10] [--rate 1000] [--json FILE] [--keep DIR]

Simulates two fingers rolling back and forth on the kidney while the object
turns (contact and angle streams at ``--rate`` Hz each, so 4 x 60 x minutes x
rate messages: 2.4 million for the defaults), writes the log, then runs
``tactloc localize`` on it as a fresh process and reports its wall time and
peak resident memory (``ru_maxrss`` of the child), and the log's size. The
issue's bound is 500 MB peak RSS. The same is done for reading alone
(``tactloc info``), to separate reading from localizing.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

SHAPE = ROOT / "shapes" / "kidney.yaml"


def scenario(minutes: float, rate: float) -> dict[str, Any]:
    duration = 60.0 * minutes
    half = 10.0  # each finger rolls forth for 10 s, then back (ramps of 1 s between)

    def swing(w: float) -> list[list[float]]:
        out = []
        for k in range(int(duration / half) + 2):
            sign = 1.0 if k % 2 == 0 else -1.0
            out += [[k * half + 0.5, sign * w], [(k + 1) * half - 0.5, sign * w]]
        return out

    return {
        "duration": duration,
        "object": {"free": True, "omega": swing(0.05)},
        "fingers": [
            {"radius": 0.006, "start": 0.03, "omega": swing(0.6)},
            {"radius": 0.006, "start": 0.19, "omega": swing(-0.5)},
        ],
        "rates": {"contact": rate, "angle": rate, "position": 10, "truth": 10},
        "noise": {"u": 0.004, "angle": 0.0005},
        "jitter": 0.00005,
        "seed": 7,
    }


def run_child(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of a fresh process running ``cmd``."""
    script = (
        "import resource, subprocess, sys, time\n"
        "t0 = time.perf_counter()\n"
        "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL)\n"
        "dt = time.perf_counter() - t0\n"
        "print(dt, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script, *cmd], check=True, capture_output=True, text=True
    ).stdout.split()
    return float(out[0]), float(out[1]) / 1024.0  # ru_maxrss is in KiB on Linux


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--json", type=Path, help="Also write the records as JSON.")
    ap.add_argument("--keep", type=Path, help="Write the log here (default: a temporary folder).")
    args = ap.parse_args()
    from tactloc.api import simulate_log

    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        log = folder / "long.mcap"
        t0 = time.perf_counter()
        simulate_log(scenario(args.minutes, args.rate), log, shape=SHAPE)
        simulate_s = time.perf_counter() - t0
        messages = int(4 * 60 * args.minutes * args.rate)
        tactloc = [sys.executable, "-m", "tactloc.cli"]
        info_s, info_mb = run_child([*tactloc, "info", str(log)])
        loc_s, loc_mb = run_child([*tactloc, "localize", str(log), "--shape", str(SHAPE)])
        size_mb = log.stat().st_size / 2**20
        own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    records = [
        {"name": "simulate_and_write", "seconds": simulate_s, "peak_rss_mb": own},
        {"name": "info", "seconds": info_s, "peak_rss_mb": info_mb},
        {"name": "localize", "seconds": loc_s, "peak_rss_mb": loc_mb},
    ]
    print(
        f"log: {args.minutes:g} min, {args.rate:g} Hz per stream, ~{messages} finger messages, "
        f"{size_mb:.1f} MB"
    )
    print(f"{'step':<20} {'seconds':>9} {'peak RSS MB':>12}")
    for r in records:
        print(f"{r['name']:<20} {r['seconds']:>9.1f} {r['peak_rss_mb']:>12.0f}")
    print(
        f"localize peak RSS {loc_mb:.0f} MB of the 500 MB allowed; "
        f"reading is {100 * info_s / loc_s:.0f}% of the localize time"
    )
    if args.json:
        doc = {
            "minutes": args.minutes,
            "rate": args.rate,
            "messages": messages,
            "log_mb": size_mb,
            "records": records,
        }
        args.json.write_text(json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
