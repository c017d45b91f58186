#!/usr/bin/env python3
"""tactloc benchmarks: a table of timings and ratios measured in one process.

Usage::

    python benchmarks/run.py [--json FILE] [--quick]

Records (also written by ``--json``) are ``{"name", "n", "seconds",
"ratio_to_perimeter"}``:

* ``perimeter``: |alpha'| at N equal parameter steps with the curve's own
  evaluator, summed (best of 7) -- the yardstick of the later paper;
* ``precompute``: building the arc-length profile at resolution N (best of 3);
* ``one_finger_search``: the all-segment search for one (L, theta) (best of 7);
* ``one_finger_marching``: the paper's marching for the same query (best of 3),
  with its increment count in ``"increments"``;
* ``localize_command`` / ``import_dependencies``: ``tactloc localize`` on a sample
  log, and importing the dependency modules it uses, as fresh processes (best of 3).

Issue 16's records (``benchmarks/speed.py``): ``evaluate_exact`` (per curve
kind), ``localize_one_finger_log``, ``localize_two_finger_log``,
``localize_no_fit_log``, ``batch_logs_per_second``, ``read_per_message``,
``info_long_log``, ``localize_long_log``. ``--check targets.json`` compares the
records with the targets there and exits 1 on a miss; ``--only speed`` runs
issue 16's measurements alone, ``--no-long`` skips the 10-minute log (a
miss of its targets then), ``--long-log FILE`` reuses (or keeps) that log.

Machines here are shared and noisy: read the ratios, not the seconds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from speed import best_of  # noqa: E402  (benchmarks/ is on the path: this script's folder)

from tactloc.geometry.profile import Profile  # noqa: E402
from tactloc.io.shape_file import load_shape  # noqa: E402
from tactloc.localize.marching import march_segments  # noqa: E402
from tactloc.localize.one_finger import search_segments  # noqa: E402

SHAPE = ROOT / "shapes" / "kidney.yaml"
LOG = ROOT / "sample_logs" / "one-finger-kidney-noisy.mcap"
#: What `tactloc localize` imports from its dependencies (the CLI imports no more).
DEPENDENCY_IMPORTS = (
    "import numpy, scipy.interpolate, scipy.optimize, scipy.special, scipy.spatial, "
    "mcap.stream_reader, mcap.writer, yaml, click"
)


def process_time(cmd: list[str], k: int = 3) -> float:
    return best_of(k, lambda: subprocess.run(cmd, check=True, capture_output=True))


def _recall(found: np.ndarray, ref: np.ndarray, p: float) -> float:
    if ref.size == 0:
        return 1.0
    hits = 0
    for x in ref:
        d = np.abs((found - x + p / 2) % p - p / 2) if found.size else np.full((1, 2), np.inf)
        hits += bool(np.any(np.all(d < 1e-7, axis=1)))
    return hits / len(ref)


def two_finger_records(curve: Any, sizes: list[int], quick: bool) -> list[dict[str, Any]]:
    """Global all-pairs search vs the LM multi-start baseline on three-instant readings."""
    sys.path.insert(0, str(ROOT))
    from tests.localize.reference2 import brute_force_pairs

    from tactloc.kinematics.rolling import PiecewiseLinear
    from tactloc.localize.free_object import localize_two_fingers
    from tactloc.localize.noise import Noise
    from tactloc.localize.readings import readings_at
    from tactloc.localize.two_finger import global_pairs, search_pairs
    from tactloc.simulate import FingerMotion, Scenario, simulate

    out: list[dict[str, Any]] = []
    for n in sizes:
        prof = Profile(curve, n)
        p = prof.perimeter
        sc = Scenario(
            fingers=(
                FingerMotion(0.006, 0.03, PiecewiseLinear.constant(2.0)),
                FingerMotion(0.005, 0.19, PiecewiseLinear.constant(-1.9)),
            ),
            duration=3.0,
            object_omega=PiecewiseLinear.constant(0.25),
            object_free=True,
        )
        log = simulate(sc, prof).log
        rd = readings_at(log, [0.1, 1.5, 2.9])
        l0, th0 = rd.rolled(0)
        l1, th1 = rd.rolled(1)
        d = th0 - th1
        from tactloc.localize.two_finger import PairProblem

        pr = PairProblem(
            (float(l0[1]), float(l0[2])), (float(l1[1]), float(l1[2])), (float(d[1]), float(d[2]))
        )
        ref = brute_force_pairs(prof, pr.lengths0, pr.lengths1, pr.deltas)
        t = np.linspace(0.0, curve.period, n, endpoint=False)
        base = best_of(7, lambda t=t: np.hypot(*curve.derivatives(t, 1)[1].T).sum())
        fast = search_pairs(prof, pr)
        sec = best_of(5, partial(search_pairs, prof, pr))
        rec = _recall(np.column_stack([fast.s, fast.sigma]), ref, p)
        out.append(
            {
                "name": "two_finger_search",
                "n": n,
                "seconds": sec,
                "ratio_to_perimeter": sec / base,
                "recall": rec,
                "solutions": len(ref),
            }
        )
        paper = global_pairs(prof, pr)
        sec = best_of(3, partial(global_pairs, prof, pr))
        rec = _recall(np.column_stack([paper.s, paper.sigma]), ref, p)
        out.append(
            {
                "name": "two_finger_global",
                "n": n,
                "seconds": sec,
                "ratio_to_perimeter": sec / base,
                "recall": rec,
                "solutions": len(ref),
            }
        )
        if n != sizes[-1] and not quick:
            continue
        for starts in (10, 100, 1000):
            t0 = time.perf_counter()
            loc = localize_two_fingers(
                prof, rd, Noise(0.0, 0.0), method="lm", starts=starts, seed=0
            )
            sec = time.perf_counter() - t0
            found = np.array(
                [[c.contacts[0].s_start, c.contacts[1].s_start] for c in loc.candidates]
            )
            out.append(
                {
                    "name": f"lm_baseline_{starts}",
                    "n": n,
                    "seconds": sec,
                    "ratio_to_perimeter": sec / base,
                    "recall": _recall(found, ref, p),
                    "solutions": len(ref),
                }
            )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path, help="write the records to this file")
    ap.add_argument("--quick", action="store_true", help="N = 1e4 and 1e5 only")
    ap.add_argument("--check", type=Path, help="targets (JSON): exit 1 when one is missed")
    ap.add_argument(
        "--only", choices=("speed", "search"), help="only issue 16's records, or only the others"
    )
    ap.add_argument("--no-long", action="store_true", help="skip the 10-minute 1 kHz log")
    ap.add_argument("--long-log", type=Path, help="the 10-minute log: reused, or written here")
    args = ap.parse_args(argv)
    records: list[dict[str, Any]] = []
    if args.only != "speed":
        records += search_records(args.quick)
    if args.only != "search":
        records += speed_records(not args.no_long, args.long_log)
    if args.json:
        args.json.write_text(json.dumps(records, indent=2) + "\n")
    if args.check:
        import speed

        missed = speed.check(records, json.loads(args.check.read_text()))
        for m in missed:
            print(f"MISSED {m}")
        print(f"targets: {'all met' if not missed else f'{len(missed)} missed'}")
        return 1 if missed else 0
    return 0


def speed_records(long: bool, long_log: Path | None) -> list[dict[str, Any]]:
    """Issue 16's records (``benchmarks/speed.py``), printed as they come."""
    import speed

    records = speed.evaluate_records()
    print(f"{'evaluate_exact':<16}{'curve':>9}{'fixed us':>10}{'ns/pt 1e3':>11}{'ns/pt 1e5':>11}")
    for r in records:
        print(
            f"{'':<16}{r['curve']:>9}{r['fixed_us']:>10.1f}{r['ns_per_point_1000']:>11.0f}"
            f"{r['ns_per_point_100000']:>11.0f}"
        )
    for r in speed.per_log_records():
        records.append(r)
        parts = ", ".join(f"{k} {v:.3f} s" for k, v in r["variants"].items())
        extra = f"; / answers {r['ratio_to_answers']:.2f}" if "ratio_to_answers" in r else ""
        print(f"{r['name']:<26} {r['seconds']:.3f} s ({parts}; exit {r['exit']}){extra}")
    for r in speed.command_records():
        records.append(r)
        if "ratio_to_imports" in r:
            print(f"{r['name']:<26} {r['seconds']:.3f} s, / imports {r['ratio_to_imports']:.2f}")
    for r in speed.batch_records():
        records.append(r)
        print(
            f"{r['name']:<26} {r['per_core']:.2f} logs/s on 1 core, {r['all_cores']:.2f} on "
            f"{r['cores']} (x{r['speedup']:.2f})"
        )
    if long:
        for r in speed.long_log_records(long_log):
            records.append(r)
            fields = ", ".join(f"{k} {v:.4g}" for k, v in r.items() if k != "name")
            print(f"{r['name']:<26} {fields}")
    return records


def search_records(quick: bool) -> list[dict[str, Any]]:
    """The searches' records (issues 4 and 5), printed as a table."""
    curve = load_shape(SHAPE).curve
    sizes = [10_000, 100_000] if quick else [10_000, 100_000, 1_000_000]
    records: list[dict[str, Any]] = []
    for n in sizes:
        t = np.linspace(0.0, curve.period, n, endpoint=False)

        def perimeter(t: np.ndarray = t) -> float:
            d = curve.derivatives(t, 1)[1]
            return float(np.hypot(d[:, 0], d[:, 1]).sum() * curve.period / t.size)

        base = best_of(7, perimeter)
        pre = best_of(3, lambda n=n: Profile(curve, n))
        prof = Profile(curve, n)
        length = 0.3 * prof.perimeter
        theta = float(prof.window([0.2 * prof.perimeter], length)[0])
        search_segments(prof, length, theta)  # warm caches (two-turn arrays)
        search = best_of(7, partial(search_segments, prof, length, theta))
        march = best_of(3, partial(march_segments, prof, length, theta))
        steps = march_segments(prof, length, theta).steps
        for name, sec in (
            ("perimeter", base),
            ("precompute", pre),
            ("one_finger_search", search),
            ("one_finger_marching", march),
        ):
            rec: dict[str, Any] = {
                "name": name,
                "n": n,
                "seconds": sec,
                "ratio_to_perimeter": sec / base,
            }
            if name == "one_finger_marching":
                rec["increments"] = steps
            records.append(rec)
    records += two_finger_records(curve, [10_000, 100_000], quick)
    cmd = [sys.executable, "-m", "tactloc.cli", "localize", str(LOG), "--shape", str(SHAPE)]
    loc = process_time(cmd)
    imp = process_time([sys.executable, "-c", DEPENDENCY_IMPORTS])
    records.append(
        {"name": "import_dependencies", "n": 0, "seconds": imp, "ratio_to_perimeter": None}
    )
    records.append(
        {
            "name": "localize_command",
            "n": 0,
            "seconds": loc,
            "ratio_to_perimeter": None,
            "ratio_to_imports": loc / imp,
        }
    )
    print(f"{'name':<22}{'N':>10}{'seconds':>12}{'/ perimeter':>14}{'recall':>9}")
    for r in records:
        ratio = "" if r["ratio_to_perimeter"] is None else f"{r['ratio_to_perimeter']:.3f}"
        recall = f"{r['recall']:.2f}" if "recall" in r else ""
        print(f"{r['name']:<22}{r['n']:>10}{r['seconds']:>12.5f}{ratio:>14}{recall:>9}")
    per = {r["n"]: r["seconds"] / r["n"] for r in records if r["name"] == "one_finger_search"}
    if 1_000_000 in per:
        print(f"search time per sample, N=1e6 / N=1e5: {per[1_000_000] / per[100_000]:.3f}")
    print(f"localize command / dependency imports: {loc / imp:.3f}")
    return records


if __name__ == "__main__":
    sys.exit(main())
