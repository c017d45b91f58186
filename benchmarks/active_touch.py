#!/usr/bin/env python3
"""Does the advised roll tell the candidates apart? ``next-roll`` validated in the simulator.

Usage::

    python benchmarks/active_touch.py [--trials 30] [--random 30] [--fingers 1] [--jobs 2]
                                      [--errors none|radius|latency|spikes|unstated]
                                      [--shapes kidney,cam,...] [--first-seed N]
                                      [--add PART.json ...] [--json FILE]

Per trial (``tests/active_touch_trials.py``): a finger (or two on a free object)
rolls 4-8 % of the perimeter from a random start, noise u 0.004 / angle 0.0005
rad, the command's default calibration priors; the localization's advice (``next_roll``, the
defaults) is taken from the true state; the extended log (the advised roll,
then half of it) is localized. Reported per shape: the trials that needed
advice, how many ended with one location (or one symmetry class) holding the
truth (the issue: >= 95 %), how many with one location *not* holding it (a
confident wrong answer), and how many were still ambiguous after half the
advised roll (the issue: >= 50 %, so the advice is not wildly conservative).
Bundled shapes with an ambiguity, then ``--random`` random outlines (the
tests' ``random_profile``). Exit status 1 when a pooled target is missed.
A long run can be split: ``--first-seed 10`` runs seeds 10 on, and ``--add
PART.json`` pools an earlier part's trials (its ``--json``) into the table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

SHAPES = ("kidney", "cam", "limacon", "nurbs-lobe", "c-clip", "ellipse", "clover")
#: The issue's targets, over all trials that needed advice.
RESOLVED_TARGET = 0.95
HALF_TARGET = 0.5


def _profile(shape: str, seed: int) -> Any:
    from tests.localize.test_one_finger_search import random_profile

    from tactloc.geometry.profile import Profile
    from tactloc.io.shape_file import load_shape

    if shape == "random":
        return random_profile(np.random.default_rng([seed, 17]))
    return Profile(load_shape(ROOT / "shapes" / f"{shape}.yaml").curve, 8192)


#: ``--errors``: how the simulated recording departs from the model.
ERRORS: dict[str, dict[str, Any]] = {
    "none": {},
    "radius": {"radius": (0.03,)},
    "latency": {"latency": (0.02,)},
    "spikes": {"spike_fraction": 0.01, "spike_size": 0.1},
    "unstated": {"stated_noise": None},
}


def run_one(job: tuple[str, int, int, str]) -> dict[str, Any]:
    """One seeded trial: what happened, and how long the advice took."""
    from tests.active_touch_trials import run_trial

    from tactloc.simulate import SensorErrors

    shape, seed, fingers, errors = job
    prof = _profile(shape, seed)
    rng = np.random.default_rng([seed, 3])
    t0 = time.perf_counter()
    trial = run_trial(prof, rng, fingers, errors=SensorErrors(**ERRORS[errors]))
    best = trial.advice.best if trial.advice else None
    return {
        "shape": shape,
        "seed": seed,
        "outcome": trial.outcome,
        "resolved": trial.resolved,
        "wrong": trial.wrong,
        "half_ambiguous": trial.half_ambiguous,
        "length_mm": best.total_length * 1000 if best else None,
        "seconds": time.perf_counter() - t0,
    }


def table(rows: list[dict[str, Any]]) -> tuple[str, dict[str, float]]:
    """The markdown table per shape, and the pooled fractions."""
    lines = [
        (
            "| shape | trials | needed advice | one location, truth in it | confident wrong | "
            "ambiguous after half | median roll (mm) |"
        ),
        "|---|---|---|---|---|---|---|",
    ]
    pooled = {"advised": 0, "resolved": 0, "wrong": 0, "half": 0}
    for shape in dict.fromkeys(r["shape"] for r in rows):
        rs = [r for r in rows if r["shape"] == shape]
        adv = [r for r in rs if r["outcome"] == "advised"]
        res = sum(r["resolved"] for r in adv)
        wrong = sum(r["wrong"] for r in adv)
        half = sum(r["half_ambiguous"] for r in adv)
        med = np.median([r["length_mm"] for r in adv]) if adv else float("nan")
        others = {}
        for r in rs:
            if r["outcome"] != "advised":
                key = r["outcome"].split(":")[0]
                others[key] = others.get(key, 0) + 1
        extra = ", ".join(f"{v} {k}" for k, v in sorted(others.items()))
        lines.append(
            f"| {shape} | {len(rs)} | {len(adv)} ({extra or 'all'}) | {res}/{len(adv)} | {wrong} | "
            f"{half}/{len(adv)} | {med:.1f} |"
        )
        pooled["advised"] += len(adv)
        pooled["resolved"] += res
        pooled["wrong"] += wrong
        pooled["half"] += half
    n = max(pooled["advised"], 1)
    lines.append(
        f"| **all** | {len(rows)} | {pooled['advised']} | {pooled['resolved']}/{pooled['advised']} "
        f"({100 * pooled['resolved'] / n:.1f} %) | {pooled['wrong']} | "
        f"{pooled['half']}/{pooled['advised']} ({100 * pooled['half'] / n:.1f} %) | |"
    )
    return "\n".join(lines), {
        "resolved": pooled["resolved"] / n,
        "half_ambiguous": pooled["half"] / n,
        "wrong": pooled["wrong"],
        "advised": pooled["advised"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--trials", type=int, default=30, help="trials per bundled shape")
    ap.add_argument("--random", type=int, default=30, help="random outlines, one trial each")
    ap.add_argument("--fingers", type=int, choices=(1, 2), default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--errors", choices=sorted(ERRORS), default="none",
                    help="a departure from the model in every log")  # fmt: skip
    ap.add_argument("--shapes", default=",".join(SHAPES), help="bundled shapes, comma-separated")
    ap.add_argument("--first-seed", type=int, default=0, help="seeds from this one on")
    ap.add_argument("--add", type=Path, action="append", default=[],
                    help="an earlier part's --json: its trials join the table")  # fmt: skip
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    shapes = [s for s in args.shapes.split(",") if s]
    seeds = range(args.first_seed, args.first_seed + args.trials)
    jobs = [(s, k, args.fingers, args.errors) for s in shapes for k in seeds]
    jobs += [
        ("random", k, args.fingers, args.errors)
        for k in range(args.first_seed, args.first_seed + args.random)
    ]
    t0 = time.time()
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run_one, jobs, chunksize=2))
    print(f"{args.fingers} finger(s), {len(rows)} trials in {time.time() - t0:.0f} s\n")
    for part in args.add:
        rows += json.loads(part.read_text())["rows"]
    order = {s: k for k, s in enumerate(shapes)}  # the bundled shapes, then the random ones
    rows.sort(key=lambda r: (order.get(r["shape"], len(order)), r["seed"]))
    text, pooled = table(rows)
    print(text)
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "pooled": pooled}, indent=1))
    ok = pooled["resolved"] >= RESOLVED_TARGET and pooled["half_ambiguous"] >= HALF_TARGET
    return 0 if ok and pooled["wrong"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
