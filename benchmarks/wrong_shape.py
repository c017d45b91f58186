#!/usr/bin/env python3
"""How often does a log of one outline pass for another? Seeded random pairs of outlines.

Usage::

    python benchmarks/wrong_shape.py [--trials 24] [--fingers 1 2] [--seed 1] [--jobs 2]
                                     [--json FILE]

Per trial: two random outlines A and B (the tests' ``random_profile``: ellipses,
limacons, roses, star-shaped splines), a log simulated on A (one finger on a
stationary object, or two roughly opposite fingers on a free object turning at
up to 0.3 rad/s; each finger at 1-2.5 rad/s, 2-5 s, noise u 0.003 / angle 0.0005
rad, stated), localized on B with the command's default calibration priors
(radius 3 %, latency 10 ms; gain 1 % on a stationary object). Reported per
finger count: how many were refused (the right answer: B is not the object),
answered with one location (a confident wrong answer), answered with several
(ambiguous: the readings did not tell B from A), answered with a slip; and the
contact arc each answered trial had rolled. Nothing here is a target: it
measures where the readings cannot tell two outlines apart (docs/robustness.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

NOISE = (0.003, 0.0005)


def trial(args: tuple[int, int, int]) -> dict[str, Any]:
    from tests.localize.test_one_finger_search import random_profile

    from tactloc import defaults
    from tactloc.errors import TactlocError
    from tactloc.kinematics.rolling import PiecewiseLinear
    from tactloc.localize.noise import FingerPrior, Noise
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import localize_readings
    from tactloc.simulate import FingerMotion, Scenario, simulate

    fingers, seed, k = args
    rng = np.random.default_rng([seed, fingers, k])
    a, b = random_profile(rng), random_profile(rng)
    p = a.perimeter
    starts = [float(rng.uniform(0, p))]
    if fingers == 2:
        starts.append((starts[0] + p * float(rng.uniform(0.35, 0.65))) % p)
    radii = (0.006, 0.005)[:fingers]
    motions = tuple(
        FingerMotion(
            radii[g], starts[g],
            PiecewiseLinear.constant(float(rng.choice([-1, 1]) * rng.uniform(1.0, 2.5))),
        )
        for g in range(fingers)
    )  # fmt: skip
    out: dict[str, Any] = {"fingers": fingers, "seed": seed, "trial": k,
                           "a": a.curve.kind, "b": b.curve.kind}  # fmt: skip
    try:
        sc = Scenario(
            fingers=motions,
            duration=float(rng.uniform(2, 5)),
            object_omega=PiecewiseLinear.constant(
                float(rng.uniform(-0.3, 0.3)) if fingers == 2 else 0.0
            ),
            object_free=fingers == 2,
            noise_u=NOISE[0],
            noise_angle=NOISE[1],
            seed=int(rng.integers(1 << 30)),
        )
        log = simulate(sc, a).log
    except TactlocError as exc:
        out["outcome"] = "not simulated"
        out["why"] = str(exc)[:100]
        return out
    gain = defaults.GAIN_SIGMA if fingers == 1 else 0.0
    prior = FingerPrior(defaults.RADIUS_SIGMA, 0.0, defaults.LATENCY_SIGMA, 0.0, gain)
    rd = readings_at(log)
    try:
        loc = localize_readings(
            b, rd, Noise(*NOISE, "log"), object_free=fingers == 2, max_candidates=None,
            priors=(prior,) * fingers,
        )  # fmt: skip
    except TactlocError as exc:
        out["outcome"] = "refused"
        out["exit"] = exc.exit_status
        return out
    best = loc.candidates[0]
    out["outcome"] = (
        "slip" if loc.consistent_until is not None
        else "one location" if len(loc.candidates) == 1 else "several"
    )  # fmt: skip
    out["candidates"] = len(loc.candidates)
    out["rolled_mm"] = [1e3 * abs(float(x)) for x in loc.rolled]
    out["rolled_fraction"] = max(abs(float(x)) for x in loc.rolled) / b.perimeter
    out["radius_error"] = [
        k.radius_fitted / k.radius - 1.0 if k.radius_fitted else None for k in best.contacts
    ]
    out["chi2"], out["dof"] = best.chi2, best.dof
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--trials", type=int, default=24)
    ap.add_argument("--fingers", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    work = [(f, args.seed, k) for f in args.fingers for k in range(args.trials)]
    with ProcessPoolExecutor(args.jobs) as pool:
        records = list(pool.map(trial, work))
    print(f"{'fingers':>7s} {'trials':>6s} {'refused':>7s} {'one loc':>7s} {'several':>7s} "
          f"{'slip':>5s}  answered: rolled (% of B's perimeter)")  # fmt: skip
    for f in args.fingers:
        rs = [r for r in records if r["fingers"] == f and r["outcome"] != "not simulated"]
        n = Counter(r["outcome"] for r in rs)
        rolled = sorted(100 * r["rolled_fraction"] for r in rs if "rolled_fraction" in r)
        shown = ", ".join(f"{x:.0f}" for x in rolled) or "-"
        print(f"{f:7d} {len(rs):6d} {n['refused']:7d} {n['one location']:7d} {n['several']:7d} "
              f"{n['slip']:5d}  {shown}")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(records, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
