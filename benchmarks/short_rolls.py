#!/usr/bin/env python3
"""Is the truth among the candidates of a short two-finger roll? Seeded random rolls.

Usage::

    python benchmarks/short_rolls.py [--trials 28] [--seed 1] [--jobs 2] [--json FILE]

Per trial: two fingers (radii 6 and 5 mm, 1.2-2.5 rad/s either way, random
starts) on a bundled outline turning at up to 0.4 rad/s, 1.5 s at 100 Hz, noise
u 0.004 / angle 0.0005 rad (stated), simulated; the prefixes of 0.3, 0.45, 0.6
and 0.9 s localized with calibrated angles and without, every candidate listed
(``max_candidates=None``). A case *misses* when no candidate lies within 4 of its
sigma_s (plus 0.1 mm) of the true contacts; a miss with one feasible candidate is
a confident wrong answer. Short rolls are where the seeding equations are
noisiest (``free_object._polished``; docs/results.md, "Two fingers on a short
roll"). Nothing here is a target.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

SHAPES = ("kidney", "cam", "limacon", "clover", "nurbs-lobe", "ellipse", "c-clip")
PREFIXES = (0.3, 0.45, 0.6, 0.9)
#: How far (in the candidate's sigma_s, plus an absolute metre floor) the truth may be.
NEAR_SIGMAS, NEAR_FLOOR = 4.0, 1e-4


def trial(args: tuple[int, int]) -> list[dict[str, Any]]:
    from tests.localize.truth import arc_distance, true_s

    from tactloc.api import simulate_log
    from tactloc.errors import TactlocError
    from tactloc.geometry.profile import Profile
    from tactloc.io.log_file import read_log
    from tactloc.io.shape_file import load_shape
    from tactloc.localize.noise import resolve_noise, resolve_priors
    from tactloc.localize.readings import readings_at
    from tactloc.localize.run import localize_readings, prefix

    seed, k = args
    rng = np.random.default_rng([seed, k])
    shape = SHAPES[k % len(SHAPES)]

    def finger(radius: float) -> dict[str, Any]:
        speed = float(rng.choice([-1.0, 1.0]) * rng.uniform(1.2, 2.5))
        return {"radius": radius, "start": {"fraction": float(rng.uniform())}, "omega": speed}

    doc = {
        "shape": str(ROOT / "shapes" / f"{shape}.yaml"),
        "duration": 1.5,
        "rates": {"contact": 100, "angle": 250},
        "noise": {"u": 0.004, "angle": 0.0005},
        "jitter": 0.0005,
        "seed": int(rng.integers(1_000_000)),
        "object": {"free": True, "omega": float(rng.uniform(-0.4, 0.4))},
        "fingers": [finger(0.006), finger(0.005)],
    }
    out: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "roll.mcap"
        try:
            simulate_log(doc, path)
        except TactlocError:
            return out  # an impossible scenario (the disks would meet)
        log = read_log(path)
    profile = Profile(load_shape(ROOT / "shapes" / f"{shape}.yaml").curve)
    p = profile.perimeter
    noise = resolve_noise(None, None, log.setup.noise_u, log.setup.noise_angle)
    priors = resolve_priors(None, None, log.setup, None, None)
    rd = readings_at(log.realigned(priors.latency))
    for until in PREFIXES:
        part = prefix(rd, int(np.searchsorted(rd.t, until)))
        for calibrated in (True, False):
            case = {"shape": shape, "trial": k, "until_s": until, "calibrated": calibrated}
            try:
                loc = localize_readings(
                    profile, part, noise, object_free=True, calibrated=calibrated,
                    priors=priors.fingers, max_candidates=None,
                )  # fmt: skip
            except TactlocError as exc:
                out.append({**case, "outcome": "refused", "why": str(exc)[:120]})
                continue
            truth = [true_s(log, i, rd.t_ref_ns, loc.t_end, p) for i in range(2)]

            def near(c: Any, truth: list[float] = truth) -> bool:
                gap = arc_distance(c.s_end, truth[c.finger], p)
                return bool(gap <= NEAR_SIGMAS * c.sigma_s + NEAR_FLOOR)

            found = any(all(near(c) for c in cand.contacts) for cand in loc.candidates)
            feasible = sum(1 for c in loc.candidates if c.feasible)
            outcome = "found" if found else ("wrong alone" if feasible == 1 else "missed")
            out.append({**case, "outcome": outcome, "candidates": len(loc.candidates)})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=28)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path)
    a = ap.parse_args()
    with ProcessPoolExecutor(a.jobs) as pool:
        cases = [c for r in pool.map(trial, [(a.seed, k) for k in range(a.trials)]) for c in r]
    head = ("shape", "cases", "found", "missed", "wrong alone", "refused")
    print(f"{head[0]:<12} {head[1]:>5} {head[2]:>5} {head[3]:>6} {head[4]:>11} {head[5]:>7}")
    for shape in (*SHAPES, "all"):
        mine = [c for c in cases if shape in ("all", c["shape"])]
        if not mine:
            continue
        count = {o: sum(1 for c in mine if c["outcome"] == o) for o in
                 ("found", "missed", "wrong alone", "refused")}  # fmt: skip
        print(
            f"{shape:<12} {len(mine):>5} {count['found']:>5} {count['missed']:>6} "
            f"{count['wrong alone']:>11} {count['refused']:>7}"
        )
    for c in cases:
        if c["outcome"] in ("missed", "wrong alone"):
            print(f"  {c['outcome']}: {c['shape']} trial {c['trial']}, {c['until_s']} s, "
                  f"calibrated {c['calibrated']}, {c['candidates']} candidates")  # fmt: skip
    if a.json:
        a.json.write_text(json.dumps(cases, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
