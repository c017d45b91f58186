#!/usr/bin/env python3
"""Closed-loop grasping (issue 19, part 4): open loop against replanning, in the simulator.

Usage::

    python benchmarks/replan.py [--shapes NAME ...] [--omega 0.8] [--seeds 2] [--jobs 2]
                                [--radius-sigma S] [--min-duration SECONDS]
                                [--radius-error X] [--latency SECONDS]
                                [--spikes FRACTION] [--spike-size RAD]
                                [--correlation SECONDS] [--json FILE] [--check]

For every shape (default: the bundled ones), both signs of a 30 % error in the
object's angular velocity (the plan assumes omega_true / 1.3 or / 0.7) and a
few seeds, one trial (``tests/replan_trials.py``): two fingers roll 2 s,
that log is localized and a grasp planned with the wrong omega (a plan shorter
than ``--min-duration``, by default 1 s, slowed to it), then executed with the
true one open loop, with one replan at half time, and with a replan every 0.5 s
(each replan's plan taking effect at once, from the contacts predicted to
then). The final contact error is the larger of the two fingers', against the
original targets (and, for the replans, against the last plan's).
``--radius-error``, ``--latency``, ``--spikes`` and ``--correlation`` make every
simulated log depart from the model as a real hand's does (the logs do not say
so: the localizations fit or absorb it).

Targets (``--check`` exits 1 on a miss): every 0.5 s ends at least 10 times
closer than open loop, one replan at half time at least 3 times (ratios of the
median errors over a shape's trials), and no replanned trial ends farther than
its open loop.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

SHAPES = ["kidney", "ellipse", "nurbs-lobe", "cam", "clover", "limacon", "c-clip"]
#: Where the two fingers start (fractions of the perimeter) and how they roll (rad/s).
START = (0.08, 0.55)
ROLL = (1.5, -1.2)
TARGETS = {"every": 10.0, "half": 3.0}
#: The replan period of "every 0.5 s" (s), and the first plan's shortest duration by
#: default: two periods, so that the periodic loop replans at least once before the plan
#: ends (a shorter plan replanned "every 0.5 s" is its open loop).
PERIOD = 0.5
MIN_DURATION = 2 * PERIOD


def one(
    args: tuple[str, float, float, int, float | None, float | None, dict[str, float]],
) -> dict[str, Any]:
    from tests.replan_trials import Trial, every, run_trial

    from tactloc.errors import TactlocError
    from tactloc.geometry.profile import Profile
    from tactloc.io.shape_file import load_shape

    name, omega, error, seed, radius_sigma, min_duration, sensor = args
    shape = load_shape(ROOT / "shapes" / f"{name}.yaml")
    prof = Profile(shape.curve)
    p = prof.perimeter
    trial = Trial(
        shape, prof, (START[0] * p, START[1] * p), ROLL, omega, error, seed=seed,
        radius_sigma=radius_sigma, min_duration=min_duration or None, **sensor,
    )  # fmt: skip
    out: dict[str, Any] = {
        "shape": name, "omega": omega, "error": error, "seed": seed,
        "radius_sigma": radius_sigma, "min_duration": min_duration, **sensor,
    }  # fmt: skip
    try:
        open_loop = run_trial(trial, [])
        half = run_trial(trial, [0.5])
        often = run_trial(trial, every(PERIOD, open_loop.duration))
    except TactlocError as exc:
        out["skipped"] = str(exc)
        return out
    out.update(
        open_mm=1e3 * open_loop.error,
        half_mm=1e3 * half.error,
        half_final_mm=1e3 * half.error_final,
        every_mm=1e3 * often.error,
        every_final_mm=1e3 * often.error_final,
        replans=often.replans,
        duration=open_loop.duration,
        notes=list(half.notes + often.notes),
    )
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--shapes", nargs="*", default=SHAPES)
    ap.add_argument("--omega", type=float, default=0.8, help="true object angular velocity, rad/s")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument(
        "--radius-sigma",
        type=float,
        default=None,
        help="the radius prior of every localization (default: tactloc's, 0.03; a calibrated "
        "hand's is about 0.003)",
    )
    ap.add_argument(
        "--min-duration",
        type=float,
        default=MIN_DURATION,
        help="slow every first plan shorter than this many seconds down to it (default: two "
        "replan periods, so that 'every 0.5 s' replans at least once before the plan ends; 0: "
        "each plan the shortest the fingers' fastest turn allows, some then half a second "
        "long, where 'every 0.5 s' never replans)",
    )
    ap.add_argument(
        "--radius-error",
        type=float,
        default=0.0,
        help="the logs state each fingertip's radius (1 + this) times the true one (a compliant "
        "fingertip; default 0: as stated)",
    )
    ap.add_argument(
        "--latency",
        type=float,
        default=0.0,
        help="seconds every contact stream lags the finger angles (the logs do not say; the "
        "localizations fit it under their latency prior, 10 ms by default)",
    )
    ap.add_argument(
        "--spikes",
        type=float,
        default=0.0,
        help="this fraction of the contact-angle samples is off by +- --spike-size",
    )
    ap.add_argument("--spike-size", type=float, default=0.05, help="rad (default 0.05)")
    ap.add_argument(
        "--correlation",
        type=float,
        default=0.0,
        help="seconds: the sensor noise is AR(1) with this correlation time (default 0: white)",
    )
    ap.add_argument("--json", type=Path)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    sensor = {
        "radius_error": args.radius_error,
        "latency": args.latency,
        "spike_fraction": args.spikes,
        "spike_size": args.spike_size if args.spikes else 0.0,
        "correlation_time": args.correlation,
    }
    work = [
        (name, args.omega, err, seed, args.radius_sigma, args.min_duration, sensor)
        for name in args.shapes
        for err in (0.3, -0.3)
        for seed in range(args.seeds)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        records = list(pool.map(one, work))
    print(
        f"{'shape':12s} {'error':>6s} {'seed':>4s} {'open mm':>8s} {'half mm':>8s} {'x':>6s} "
        f"{'every mm':>8s} {'x':>6s} {'replans':>7s}"
    )
    for r in records:
        if "skipped" in r:
            print(f"{r['shape']:12s} {r['error']:+6.1f} {r['seed']:4d} skipped: {r['skipped']}")
            continue
        print(
            f"{r['shape']:12s} {r['error']:+6.1f} {r['seed']:4d} {r['open_mm']:8.3f} "
            f"{r['half_mm']:8.3f} {r['open_mm'] / r['half_mm']:6.1f} {r['every_mm']:8.3f} "
            f"{r['open_mm'] / r['every_mm']:6.1f} {r['replans']:7d}"
        )
    missed = []
    print()
    print(f"{'shape':12s} {'median open':>11s} {'half x':>7s} {'every x':>8s} {'farther':>7s}")
    for name in args.shapes:
        rs = [r for r in records if r["shape"] == name and "skipped" not in r]
        if not rs:
            continue
        med = {k: float(np.median([r[k] for r in rs])) for k in ("open_mm", "half_mm", "every_mm")}
        xs = {"half": med["open_mm"] / med["half_mm"], "every": med["open_mm"] / med["every_mm"]}
        farther = sum(r["half_mm"] > r["open_mm"] or r["every_mm"] > r["open_mm"] for r in rs)
        print(
            f"{name:12s} {med['open_mm']:11.3f} {xs['half']:7.1f} {xs['every']:8.1f} {farther:7d}"
        )
        for key, bound in TARGETS.items():
            if not xs[key] >= bound:
                missed.append(f"{name}: {key} {xs[key]:.1f}x < {bound:g}x")
        if farther:
            missed.append(f"{name}: {farther} replanned trials ended farther than open loop")
    if args.json:
        args.json.write_text(json.dumps(records, indent=1, default=_plain) + "\n")
    if args.check:
        for m in missed:
            print("MISSED", m)
        return 1 if missed else 0
    return 0


def _plain(x: Any) -> Any:
    return None if isinstance(x, float) and not math.isfinite(x) else str(x)


if __name__ == "__main__":
    sys.exit(main())
