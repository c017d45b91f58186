#!/usr/bin/env python3
"""Which part is this? ``localize --shape A --shape B ...`` validated in the simulator.

Usage::

    python benchmarks/recognition.py [--logs 10] [--random 2] [--jobs 2] [--json FILE]

Logs (one finger, 3 s at 2 rad/s from a random start, noise u 0.004 / angle
0.0005 rad, the default calibration priors) are simulated on every bundled
shape and on ``--random`` random outlines (written to a temporary library), and
each log is recognized against the whole library, without and with flipped
variants. Reported per shape: recognized as itself, not recognized (several
fit, or none), and recognized as another shape (a confident wrong answer: the
issue's target is none). A log not recognized is then rolled on as the
recognition's ``advice`` says (``next-roll`` across the fitting shapes) and
recognized again: the issue's target is >= 95 % recognized as itself. Exit
status 1 when any log is recognized wrongly.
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

SHAPES = ("kidney", "cam", "limacon", "nurbs-lobe", "c-clip", "ellipse", "clover")


def _random_shape(k: int, folder: Path) -> Path:
    """A random star-shaped spline outline as a shape file."""
    rng = np.random.default_rng([k, 23])
    while True:
        n = int(rng.integers(6, 10))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        if np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 0.3:
            continue
        rad = 0.03 * (1 + 0.15 * rng.uniform(-1, 1, n))
        pts = [[float(r * np.cos(a)), float(r * np.sin(a))] for r, a in zip(rad, ang, strict=True)]
        path = folder / f"random-{k}.yaml"
        path.write_text(
            f"format: 1\nname: random-{k}\ncurve:\n  type: spline\n  points: {json.dumps(pts)}\n"
        )
        return path


#: The first roll (s) and the finger (m).
DURATION = 3.0
RADIUS = 0.005


def _scenario(shape_path: str, seed: int, start: float, omega: float) -> dict[str, Any]:
    return {
        "shape": shape_path,
        "duration": DURATION,
        "rates": {"contact": 100, "angle": 100},
        "noise": {"u": 0.004, "angle": 0.0005},
        "seed": seed,
        "fingers": [{"radius": RADIUS, "start": {"fraction": start}, "omega": omega}],
    }


def run_one(job: tuple[str, str, int, bool]) -> dict[str, Any]:
    from tactloc.api import simulate_log
    from tactloc.errors import TactlocError
    from tactloc.recognition import recognize

    shape_path, library, seed, flipped = job
    name = Path(shape_path).stem
    rng = np.random.default_rng([seed, 5])
    start, omega = float(rng.uniform()), float(rng.choice([-2.0, 2.0]))
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "log.mcap"
        try:
            simulate_log(_scenario(shape_path, seed, start, omega), log)
        except TactlocError as exc:
            return {"shape": name, "outcome": f"skipped: {exc}"[:60]}
        rec = recognize(log, [library], allow_flipped=flipped)
        got = rec.recognized.name if rec.recognized else None
        outcome = "right" if got == name else ("none" if got is None else "WRONG")
        row = {"shape": name, "flipped": flipped, "outcome": outcome, "recognized": got,
               "fitting": [f.name for f in rec.fitting]}  # fmt: skip
        best = rec.advice.best if rec.advice is not None else None
        if got is None and best is not None:
            row.update(_advised(shape_path, library, seed, flipped, start, omega, best))
    return row


def _advised(
    shape_path: str, library: str, seed: int, flipped: bool, start: float, omega: float, best: Any
) -> dict[str, Any]:
    """The same log rolled on by the advised roll (turning back when it says backward),
    recognized again."""
    from tactloc.api import simulate_log
    from tactloc.errors import TactlocError
    from tactloc.io.log_file import read_log
    from tactloc.recognition import recognize

    length = best.rolls[0].length
    after = abs(omega) if length > 0 else -abs(omega)
    name = Path(shape_path).stem
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "longer.mcap"
        horizon = DURATION + 4.0 * abs(length) / (abs(omega) * RADIUS * 0.5) + 0.5
        try:
            simulate_log(
                {**_scenario(shape_path, seed, start, omega), "duration": horizon,
                 "fingers": [{"radius": RADIUS, "start": {"fraction": start},
                              "omega": [[0.0, omega], [DURATION, omega],
                                        [DURATION + 1e-4, after]]}]},
                log,
            )  # fmt: skip
        except TactlocError as exc:
            return {"advised": f"skipped: {exc}"[:60]}
        data = read_log(log)
        truth = data.ground_truth
        assert truth is not None
        t_ns = truth.contact_t_ns[0].astype(float)
        from tactloc.geometry.profile import Profile
        from tactloc.io.shape_file import load_shape

        perimeter = Profile(load_shape(shape_path).curve, 2048).perimeter
        s = np.unwrap(truth.contact_s[0], period=perimeter)
        s0 = float(np.interp(data.t_ref_ns + DURATION * 1e9, t_ns, s))
        moved = np.abs(s - s0) >= abs(length)
        later = t_ns >= data.t_ref_ns + DURATION * 1e9
        if not np.any(moved & later):
            return {"advised": "skipped: the roll did not reach its length"}
        until = (t_ns[np.argmax(moved & later)] - data.t_ref_ns) / 1e9
        # the log cut there: its own contact samples (the default instants), not a grid
        # between them (interpolated u has less noise than the log states: the acceptance
        # test would be lenient, docs/results.md)
        from tactloc.localize.readings import default_instants

        tu, _ = default_instants(data)
        at = [float(x) for x in tu[tu <= until]]
        rec = recognize(log, [library], allow_flipped=flipped, at=at)
    got = rec.recognized.name if rec.recognized else None
    return {"advised": "right" if got == name else ("none" if got is None else "WRONG"),
            "advised_mm": abs(length) * 1000}  # fmt: skip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--logs", type=int, default=10, help="logs per shape")
    ap.add_argument("--random", type=int, default=2, help="random outlines added to the library")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        lib = Path(tmp) / "library"
        lib.mkdir()
        shapes = []
        for s in SHAPES:
            dst = lib / f"{s}.yaml"
            dst.write_text((ROOT / "shapes" / f"{s}.yaml").read_text())
            shapes.append(dst)
        shapes += [_random_shape(k, lib) for k in range(args.random)]
        jobs = [
            (str(s), str(lib), seed, flipped)
            for s in shapes
            for seed in range(args.logs)
            for flipped in (False, True)
        ]
        t0 = time.time()
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(run_one, jobs, chunksize=2))
    lines = [
        "| shape | logs | flipped variants | recognized as itself | not recognized | WRONG |",
        "|---|---|---|---|---|---|",
    ]
    wrong = 0
    for s in dict.fromkeys(r["shape"] for r in rows):
        for flipped in (False, True):
            rs = [r for r in rows if r["shape"] == s and r.get("flipped") == flipped]
            right = sum(r["outcome"] == "right" for r in rs)
            none = sum(r["outcome"] == "none" for r in rs)
            bad = sum(r["outcome"] == "WRONG" for r in rs)
            wrong += bad
            lines.append(
                f"| {s} | {len(rs)} | {'yes' if flipped else 'no'} | {right} | {none} | {bad} |"
            )
    total = [r for r in rows if r["outcome"] in ("right", "none", "WRONG")]
    right = sum(r["outcome"] == "right" for r in total)
    share = 100 * right / max(len(total), 1)
    none = sum(r["outcome"] == "none" for r in total)
    lines.append(f"| **all** | {len(total)} | | {right} ({share:.1f} %) | {none} | {wrong} |")
    adv = [r for r in rows if "advised" in r and not r["advised"].startswith("skipped")]
    adv_right = sum(r["advised"] == "right" for r in adv)
    adv_wrong = sum(r["advised"] == "WRONG" for r in adv)
    wrong += adv_wrong
    print(f"{len(rows)} recognitions in {time.time() - t0:.0f} s\n")
    print("\n".join(lines))
    print(
        f"\nnot recognized, then rolled as `next-roll` across the fitting shapes advises: "
        f"{len(adv)} logs; recognized as itself {adv_right} "
        f"({100 * adv_right / max(len(adv), 1):.1f} %), wrongly {adv_wrong}, still not "
        f"{len(adv) - adv_right - adv_wrong}"
    )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.exit(main())
