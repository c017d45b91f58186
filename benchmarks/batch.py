#!/usr/bin/env python3
"""Batch throughput: logs per second of ``tactloc localize FOLDER`` with 1 and with all cores.

Usage::

    python benchmarks/batch.py [--count 200] [--json FILE] [--keep DIR]

Simulates ``--count`` sample-sized logs on the kidney (3 s each, like
``sample_logs/``: half one finger on the stationary object, half two fingers on
the free object, with seeded random starts and speeds), then runs
``tactloc localize FOLDER --shape kidney.yaml --jobs J`` as a fresh process for
J = 1 and J = the number of CPUs, and reports logs per second and the speed-up
(a ratio measured in one run). The JSON Lines outputs of both runs are
checked to be identical.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

SHAPE = ROOT / "shapes" / "kidney.yaml"


def scenario(k: int, rng: np.random.Generator) -> dict[str, Any]:
    noise = {"u": 0.004, "angle": 0.0005}
    if k % 2 == 0:
        return {
            "duration": 3.0,
            "fingers": [
                {
                    "radius": 0.006,
                    "start": {"fraction": float(rng.uniform(0, 1))},
                    "omega": float(rng.uniform(1.5, 2.5)),
                }
            ],
            "rates": {"contact": 100, "angle": 250},
            "noise": noise,
            "jitter": 0.0005,
            "seed": k,
        }
    a = float(rng.uniform(0, 1))
    return {
        "duration": 3.0,
        "object": {"free": True, "omega": float(rng.uniform(0.1, 0.3))},
        "fingers": [
            {"radius": 0.006, "start": {"fraction": a}, "omega": float(rng.uniform(1.5, 2.2))},
            {
                "radius": 0.005,
                "start": {"fraction": (a + 0.5) % 1.0},
                "omega": -float(rng.uniform(1.5, 2.2)),
            },
        ],
        "rates": {"contact": 100, "angle": 250},
        "noise": noise,
        "jitter": 0.0005,
        "seed": k,
    }


def main() -> None:
    from tactloc.api import simulate_log
    from tactloc.batch import default_jobs
    from tactloc.errors import TactlocError

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--json", type=Path, help="Also write the records as JSON.")
    ap.add_argument("--keep", type=Path, help="Write the logs here (default: a temporary folder).")
    args = ap.parse_args()
    rng = np.random.default_rng(2026)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp) / "logs"
        folder.mkdir(parents=True, exist_ok=True)
        made = 0
        k = 0
        while made < args.count:
            try:  # a random start can make an impossible scenario (disks meeting): skip it
                simulate_log(scenario(k, rng), folder / f"log{made:04d}.mcap", shape=SHAPE)
                made += 1
            except TactlocError:
                pass
            k += 1
        records = []
        outputs = []
        cpus = default_jobs()
        for jobs in sorted({1, cpus}):
            cmd = [
                sys.executable,
                "-m",
                "tactloc.cli",
                "localize",
                str(folder),
                "--shape",
                str(SHAPE),
                "--jobs",
                str(jobs),
            ]
            t0 = time.perf_counter()
            r = subprocess.run(cmd, capture_output=True, text=True, check=False)
            dt = time.perf_counter() - t0
            lines = r.stdout.splitlines()
            kinds = [json.loads(x)["kind"] for x in lines]
            records.append(
                {
                    "jobs": jobs,
                    "logs": len(lines),
                    "seconds": dt,
                    "logs_per_second": len(lines) / dt,
                    "localized": kinds.count("localization"),
                    "errors": kinds.count("error"),
                    "exit_status": r.returncode,
                }
            )
            outputs.append(r.stdout)
    same = all(o == outputs[0] for o in outputs)
    print(f"{args.count} logs on {SHAPE.name}, {cpus} CPUs; outputs identical: {same}")
    print(f"{'jobs':>4} {'seconds':>9} {'logs/s':>8} {'localized':>10} {'errors':>7}")
    for r in records:
        print(
            f"{r['jobs']:>4} {r['seconds']:>9.1f} {r['logs_per_second']:>8.2f} "
            f"{r['localized']:>10} {r['errors']:>7}"
        )
    if len(records) > 1:
        print(f"speed-up with {cpus} jobs: {records[0]['seconds'] / records[-1]['seconds']:.2f}x")
    if args.json:
        args.json.write_text(
            json.dumps(
                {"count": args.count, "cpus": cpus, "identical": same, "records": records}, indent=2
            )
            + "\n"
        )


if __name__ == "__main__":
    main()
