#!/usr/bin/env python3
"""Is sigma_s honest? RMS(error / sigma_s) over seeded one-finger logs on random outlines.

Usage::

    python benchmarks/honesty.py [--logs 50] [--draw radius,latency,gain] [--json FILE]

Each log: a random outline (the tests' ``random_profile``), one finger rolling 2 s
at a speed that changes by half, noise u 0.004 / angle 0.0005 rad; the model
errors named by ``--draw`` are drawn from the default priors (radius ~ N(0, 3 %),
|latency| ~ |N(0, 10 ms)|, gain ~ N(0, 1 %)); the log is localized with every
default prior (radius, latency, gain), as ``tactloc localize`` does. Reports the
RMS of the truth's distance from the nearest candidate over that candidate's
sigma_s (honest: about 1; the issue's band is [0.7, 1.4]), the largest, how
many exceed 3 and 5, and how many were refused (refusals are left out of the RMS).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

from tests.localize.test_one_finger_search import random_profile  # noqa: E402

from tactloc import defaults  # noqa: E402
from tactloc.errors import NoSolutionError  # noqa: E402
from tactloc.kinematics.rolling import PiecewiseLinear  # noqa: E402
from tactloc.localize.noise import FingerPrior, Noise  # noqa: E402
from tactloc.localize.readings import readings_at  # noqa: E402
from tactloc.localize.run import localize_readings  # noqa: E402
from tactloc.simulate import FingerMotion, Scenario, SensorErrors, simulate  # noqa: E402

NOISE = Noise(0.004, 0.0005, "log")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--logs", type=int, default=50)
    ap.add_argument("--draw", default="radius,latency,gain")
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    draw = set(filter(None, args.draw.split(",")))
    prior = FingerPrior(
        defaults.RADIUS_SIGMA, 0.0, defaults.LATENCY_SIGMA, 0.0, defaults.GAIN_SIGMA
    )
    rng = np.random.default_rng(args.seed)
    z: list[float] = []
    refused = 0
    while len(z) + refused < args.logs:
        prof = random_profile(rng)
        err = float(rng.normal(0, defaults.RADIUS_SIGMA)) if "radius" in draw else 0.0
        lag = abs(float(rng.normal(0, defaults.LATENCY_SIGMA))) if "latency" in draw else 0.0
        gain = float(rng.normal(0, defaults.GAIN_SIGMA)) if "gain" in draw else 0.0
        w = float(rng.choice([-1, 1]) * rng.uniform(1.5, 3.0))
        speed = PiecewiseLinear(np.array([0.0, 1.0, 2.0]), np.array([w, 1.5 * w, w]))
        sc = Scenario(
            fingers=(FingerMotion(0.005, float(rng.uniform(0, prof.perimeter)), speed),),
            duration=2.0,
            noise_u=0.004,
            noise_angle=0.0005,
            seed=int(rng.integers(1 << 30)),
            errors=SensorErrors(radius=(err,), latency=(lag,), u_gain=(gain,)),
        )
        try:
            log = simulate(sc, prof).log
        except Exception:  # an impossible path on this outline: draw again
            continue
        rd = readings_at(log)
        try:
            loc = localize_readings(prof, rd, NOISE, max_candidates=None, priors=(prior,))
        except NoSolutionError:
            refused += 1
            continue
        truth = log.ground_truth
        assert truth is not None
        t_ns = rd.t_ref_ns + loc.t_end * 1e9
        s_true = truth.contact_at(0, t_ns, prof.perimeter)
        best = math.inf
        for c in loc.candidates:
            k = c.contacts[0]
            if k.s_start_range is not None:
                best = math.nan  # a continuum: no single position to compare
                break
            d = (k.s_end - s_true) % prof.perimeter
            best = min(best, min(d, prof.perimeter - d) / k.sigma_s)
        if not math.isnan(best):
            z.append(best)
    arr = np.array(z)
    out = {
        "kind": "honesty",
        "draw": sorted(draw),
        "logs": len(z),
        "refused": refused,
        "rms": float(np.sqrt(np.mean(arr**2))) if arr.size else math.nan,
        "max": float(arr.max()) if arr.size else math.nan,
        "beyond_3": int(np.count_nonzero(arr > 3)),
        "beyond_5": int(np.count_nonzero(arr > 5)),
    }
    print(
        f"draw {','.join(sorted(draw)) or 'none'}: {out['logs']} logs, {refused} refused; "
        f"RMS(err/sigma_s) {out['rms']:.2f}, max {out['max']:.1f}, "
        f">3: {out['beyond_3']}, >5: {out['beyond_5']}"
    )
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
