#!/usr/bin/env python3
"""The realism matrix: how localization fares when a recording departs from the model.

Usage::

    python benchmarks/realism.py [--seeds 3] [--jobs N] [--json FILE] [--docs docs/robustness.md]
                                 [--keep DIR] [--only CELL,...]

Every cell is a model error (``errors:`` of a scenario, ``docs/scenario-format.md``)
applied to every case (one finger on the stationary kidney; two fingers on the
free kidney with calibrated angles, and without) and ``--seeds`` seeded random
starts. Each run simulates the scenario to an MCAP file, localizes it with the
default settings (``tactloc.api.localize``, as ``tactloc localize`` does), and
records: the exit status, the truth's distance from the nearest candidate in
mm and in that candidate's sigma_s (the worst finger; the nearest, so that a
symmetric twin ranked first does not count as wrong), whether that candidate
is the best one, and the fitted calibration. A cell **fails** when a run gives
exit 0 with the truth beyond 5 sigma of every candidate: a confident wrong
answer. ``--keep DIR`` keeps each run's scenario (YAML) and log, so that every
cell is reproducible with ``tactloc simulate DIR/CELL-CASE-SEED.yaml``.

``--docs`` writes the matrix as markdown (``docs/robustness.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

SHAPE = ROOT / "shapes" / "kidney.yaml"
NOISE = {"u": 0.004, "angle": 0.0005}
#: finger speeds that change every second (latency and radius are observable)
SPEEDS = [[0.0, 1.5], [1.0, 2.5], [2.0, 1.5], [3.0, 2.5], [4.0, 1.5], [5.0, 2.5]]
SPEEDS_1 = [[0.0, -1.5], [1.5, -2.5], [3.0, -1.5], [4.5, -2.5], [5.0, -2.3]]
#: seconds rolled per case: uncalibrated angles tell only the turning's
#: difference, and 3 s of it leaves the kidney ambiguous even for the exact model
DURATION = {"one": 3.0, "two-cal": 3.0, "two-uncal": 5.0}
#: a confident wrong answer: exit 0 with the truth beyond this many sigmas of every candidate
WRONG_SIGMAS = 5.0
#: cells that must answer well with the default settings (issue 15's second done-when):
#: exit 0, the best candidate within GOOD_SIGMAS of the truth and the fitted radii
#: within GOOD_SIGMAS of their sigmas of the true ones; the latency cells may
#: instead refuse naming the latency
MUST_ANSWER = (
    "radius+1%",
    "radius+2%",
    "radius+5%",
    "radius-5%",
    "ar1-20ms",
    "spikes-1%",
    "noise-x2-under",
)
MAY_NAME_LATENCY = ("latency-5ms", "latency-10ms", "latency-20ms")
GOOD_SIGMAS = 3.0

#: cell name -> (what it is, the scenario's `errors:`)
CELLS: dict[str, tuple[str, dict[str, Any]]] = {
    "none": ("the model exactly", {}),
    "radius+1%": ("radius stated 1 % too large", {"radius": 0.01}),
    "radius+2%": ("radius stated 2 % too large", {"radius": 0.02}),
    "radius+5%": ("radius stated 5 % too large", {"radius": 0.05}),
    "radius-5%": ("radius stated 5 % too small", {"radius": -0.05}),
    "u-gain-3%": ("u recorded 3 % large", {"u_gain": 0.03}),
    "u-drift": ("u drifts 0.0067 rad/s: 0.02 rad over 3 s", {"u_drift": 0.0067}),
    "latency-5ms": ("contact stream 5 ms late", {"latency": 0.005}),
    "latency-10ms": ("contact stream 10 ms late", {"latency": 0.01}),
    "latency-20ms": ("contact stream 20 ms late", {"latency": 0.02}),
    "ar1-20ms": ("AR(1) noise, 20 ms correlation", {"correlation_time": 0.02}),
    "spikes-1%": ("1 % of u samples off by 0.1 rad", {"spikes": {"fraction": 0.01, "size": 0.1}}),
    "noise-x2-under": (
        "true noise twice the stated",
        {"stated_noise": {"u": NOISE["u"] / 2, "angle": NOISE["angle"] / 2}},
    ),
    "noise-x2-over": (
        "true noise half the stated",
        {"stated_noise": {"u": NOISE["u"] * 2, "angle": NOISE["angle"] * 2}},
    ),
    "noise-unstated": ("the log states no noise", {"stated_noise": "none"}),
}

CASES = {
    "one": "one finger, stationary",
    "two-cal": "two fingers, free, calibrated angles",
    "two-uncal": "two fingers, free, uncalibrated angles",
}


def scenario(case: str, errors: dict[str, Any], seed: int) -> dict[str, Any]:
    """The scenario document of one run (seeded random starts)."""
    rng = np.random.default_rng([seed, 7])
    a = float(rng.uniform(0.0, 1.0))
    doc: dict[str, Any] = {
        "shape": str(SHAPE),
        "duration": DURATION[case],
        "rates": {"contact": 100, "angle": 250},
        "noise": dict(NOISE),
        "jitter": 0.0005,
        "seed": seed,
    }
    if case == "one":
        doc["fingers"] = [{"radius": 0.006, "start": {"fraction": a}, "omega": SPEEDS}]
    else:
        doc["object"] = {"free": True, "omega": 0.25}
        doc["fingers"] = [
            {"radius": 0.006, "start": {"fraction": a}, "omega": SPEEDS},
            {"radius": 0.005, "start": {"fraction": (a + 0.5) % 1.0}, "omega": SPEEDS_1},
        ]
    if errors:
        doc["errors"] = errors
    return doc


def run_one(job: tuple[str, str, int, str]) -> dict[str, Any]:
    """Simulate and localize one (cell, case, seed); the row of the matrix."""
    from tactloc.api import localize, simulate_log
    from tactloc.errors import TactlocError
    from tactloc.geometry.periodic import cyclic_difference
    from tactloc.localize.result import Localization

    cell, case, seed, folder = job
    doc = scenario(case, CELLS[cell][1], seed)
    base = Path(folder) / f"{cell}-{case}-{seed}"
    base.with_suffix(".yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    log_path = base.with_suffix(".mcap")
    row: dict[str, Any] = {"cell": cell, "case": case, "seed": seed}
    try:
        sim = simulate_log(doc, log_path)
    except TactlocError as exc:
        return {**row, "status": "scenario", "message": str(exc)}
    start = time.perf_counter()
    try:
        rep = localize(log_path, SHAPE, calibrated=case != "two-uncal")
    except TactlocError as exc:
        return {
            **row,
            "status": exc.exit_status,
            "message": str(exc)[:300],
            "seconds": time.perf_counter() - start,
        }
    loc: Localization = rep.result
    truth = sim.log.ground_truth
    p = rep.perimeter
    assert rep.readings is not None
    assert truth is not None
    t_ns = rep.readings.t_ref_ns + loc.t_end * 1e9

    def z_of(c: Any) -> tuple[float, float]:
        zs, mm = [], []
        for k in c.contacts:
            d = abs(float(cyclic_difference(k.s_end, truth.contact_at(k.finger, t_ns, p), p)))
            mm.append(1000 * d)
            zs.append(d / k.sigma_s if k.sigma_s and np.isfinite(k.sigma_s) else 0.0)
        return max(zs), max(mm)

    true_radius = [float(f["radius"]) for f in doc["fingers"]]
    scored = [z_of(c) for c in loc.candidates]
    best_i = int(np.argmin([z for z, _ in scored]))
    k0 = loc.candidates[best_i].contacts
    return {
        **row,
        "status": 0,
        "candidates": len(loc.candidates),
        "z": scored[best_i][0],
        "error_mm": scored[best_i][1],
        "nearest_is_best": best_i == 0,
        "sigma_mm": [1000 * k.sigma_s for k in k0],
        "radius_error": [
            (k.radius_fitted / k.radius - 1.0) if k.radius_fitted else None for k in k0
        ],
        "radius_z": [
            abs(k.radius_fitted - true_radius[k.finger]) / k.radius_sigma
            if k.radius_fitted and k.radius_sigma
            else None
            for k in k0
        ],
        "latency_ms": [1000 * k.latency if k.latency is not None else None for k in k0],
        "consistent_until": loc.consistent_until,
        "noise_source": loc.noise.source,
        "seconds": time.perf_counter() - start,
    }


def answered_well(r: dict[str, Any]) -> bool:
    """Exit 0, the best candidate within GOOD_SIGMAS, its radii within GOOD_SIGMAS of theirs."""
    return bool(
        r["status"] == 0
        and r["nearest_is_best"]
        and r["z"] <= GOOD_SIGMAS
        and all(z is None or z <= GOOD_SIGMAS for z in r["radius_z"])
    )


def verdict(rows: list[dict[str, Any]]) -> str:
    """FAIL when any run is a confident wrong answer; miss when a cell that must answer
    well (MUST_ANSWER, MAY_NAME_LATENCY) does not; else ok."""
    if any(r["status"] == 0 and r["z"] > WRONG_SIGMAS for r in rows):
        return "FAIL"
    for r in rows:
        if r["cell"] in MUST_ANSWER and not answered_well(r):
            return "miss"
        if r["cell"] in MAY_NAME_LATENCY and not (
            answered_well(r) or (r["status"] != 0 and "latency" in str(r.get("message", "")))
        ):
            return "miss"
    return "ok"


def cell_text(r: dict[str, Any]) -> str:
    if r["status"] == 0:
        lat = ", ".join(f"{x:.0f}" for x in r["latency_ms"] if x is not None)
        rad = ", ".join(
            f"{100 * x:+.1f}% ({z:.1f} σ)"
            for x, z in zip(r["radius_error"], r["radius_z"], strict=True)
            if x is not None and z is not None
        )
        twin = "" if r["nearest_is_best"] else " (2nd+)"
        return f"0: {r['error_mm']:.2f} mm, {r['z']:.1f} σ{twin}; r {rad}; τ {lat} ms"
    head = str(r.get("message", ""))[:60].replace("|", "/")
    return f"{r['status']}: {head}..."


def markdown(rows: list[dict[str, Any]], seeds: int, seconds: float) -> str:
    out = [
        "# Robustness: localization on recordings that depart from the model",
        "",
        "Written by `python benchmarks/realism.py --docs docs/robustness.md` (issue 15, item 9);",
        f"{seeds} seeds per cell and case, {len(rows)} runs, {seconds:.0f} s on this machine.",
        "Each entry: exit status; for 0, the truth's distance from the nearest candidate",
        "(mm, and in its sigma_s, the worst finger; `2nd+` when that candidate is not",
        "ranked first), the fitted radius errors (and the fitted radius's distance from the",
        "true one in its sigma) and latencies. A cell FAILs when a run gives exit 0 with",
        f"the truth beyond {WRONG_SIGMAS:g} sigma of every candidate; it is a miss when a cell",
        f"that must answer well ({', '.join(MUST_ANSWER)}) does not: exit 0, the best",
        f"candidate within {GOOD_SIGMAS:g} sigma, the radii within {GOOD_SIGMAS:g} of their",
        "sigmas (the latency cells may instead refuse naming the latency).",
        "Every run is reproducible: `--keep DIR` writes its scenario, for `tactloc simulate`.",
        "Each run rolls "
        + ", ".join(f"{DURATION[c]:g} s ({c})" for c in CASES)
        + ": 3 s of uncalibrated",
        "angles leave the kidney ambiguous even for the exact model.",
        "",
        "Whether `sigma_s` is honest is measured apart: `python benchmarks/honesty.py",
        "[--draw radius,latency,gain]` (one finger, 50 random outlines, every default prior;",
        "the RMS of the error over sigma_s, honest near 1).",
        "",
        "Whether a log of another outline passes for this one is measured apart too:",
        "`python benchmarks/wrong_shape.py --trials 60` (seeded pairs of random outlines,",
        "a log on one localized on the other with the default priors; the last run's",
        "records in `benchmarks/last_wrong_shape.json`). Measured 2026-12-20: one finger",
        "55 of 58 refused, 3 answered with several locations; two fingers on a free object",
        "40 of 52 refused, 12 answered with several (2-17 candidates: the readings, 8-20 %",
        "of the perimeter rolled, do not tell the two outlines apart there), and none with",
        "one location. Rolling on (`--advise`) or giving both outlines (`--shape A --shape",
        "B`) is what tells them apart. A wrong outline can still pass with one location:",
        "in an earlier ad hoc run of 43 two-finger trials, one did (two random splines of",
        "186 and 193 mm, 24 and 18 mm rolled, both radii fitted 7.5 % small, 2.5 prior",
        "sigmas each, chi2 290 of 221 degrees of freedom: under the acceptance limit).",
        "A slip is only taken when the readings after it fit somewhere too (the clean",
        "two-finger ellipse log fitted a stretch of the kidney for half its readings, and",
        "was answered as a slip before that check).",
        "",
    ]
    for case, title in CASES.items():
        out += [
            f"## {title}",
            "",
            "| cell | " + " | ".join(f"seed {s}" for s in range(seeds)) + " | verdict |",
        ]
        out.append("|---|" + "---|" * seeds + "---|")
        for cell, (what, _) in CELLS.items():
            rs = sorted(
                (r for r in rows if r["cell"] == cell and r["case"] == case),
                key=lambda r: r["seed"],
            )
            if not rs:
                continue
            out.append(
                f"| {cell} ({what}) | "
                + " | ".join(cell_text(r) for r in rs)
                + f" | {verdict(rs)} |"
            )
        out.append("")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--docs", type=Path)
    ap.add_argument("--keep", type=Path)
    ap.add_argument("--only", default=None, help="comma-separated cells")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated cases")
    args = ap.parse_args()
    cells = args.only.split(",") if args.only else list(CELLS)
    cases = args.cases.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        jobs = [(c, k, s, str(folder)) for c in cells for k in cases for s in range(args.seeds)]
        start = time.perf_counter()
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(run_one, jobs))
        seconds = time.perf_counter() - start
    print(f"{'cell':16} {'case':10} seed  result")
    for r in rows:
        print(f"{r['cell']:16} {r['case']:10} {r['seed']:4}  {cell_text(r)}")
    failed = sorted(
        {(r["cell"], r["case"]) for r in rows if r["status"] == 0 and r["z"] > WRONG_SIGMAS}
    )
    missed = sorted({(r["cell"], r["case"]) for r in rows if verdict([r]) == "miss"})
    print(f"\n{len(rows)} runs in {seconds:.0f} s; confident wrong answers in: {failed or 'none'}")
    print(f"cells that must answer well and did not: {missed or 'none'}")
    if args.json:
        args.json.write_text(
            json.dumps({"kind": "realism", "rows": rows, "seconds": seconds}, indent=1)
        )
    if args.docs:
        args.docs.write_text(markdown(rows, args.seeds, seconds) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
