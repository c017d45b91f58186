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

Machines here are shared and noisy: read the ratios, not the seconds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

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


def best_of(k: int, func: Callable[[], Any]) -> float:
    best = float("inf")
    for _ in range(k):
        t0 = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - t0)
    return best


def process_time(cmd: list[str], k: int = 3) -> float:
    return best_of(k, lambda: subprocess.run(cmd, check=True, capture_output=True))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path, help="write the records to this file")
    ap.add_argument("--quick", action="store_true", help="N = 1e4 and 1e5 only")
    args = ap.parse_args(argv)
    curve = load_shape(SHAPE).curve
    sizes = [10_000, 100_000] if args.quick else [10_000, 100_000, 1_000_000]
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
    print(f"{'name':<22}{'N':>10}{'seconds':>12}{'/ perimeter':>14}")
    for r in records:
        ratio = "" if r["ratio_to_perimeter"] is None else f"{r['ratio_to_perimeter']:.3f}"
        print(f"{r['name']:<22}{r['n']:>10}{r['seconds']:>12.5f}{ratio:>14}")
    per = {r["n"]: r["seconds"] / r["n"] for r in records if r["name"] == "one_finger_search"}
    if 1_000_000 in per:
        print(f"search time per sample, N=1e6 / N=1e5: {per[1_000_000] / per[100_000]:.3f}")
    print(f"localize command / dependency imports: {loc / imp:.3f}")
    if args.json:
        args.json.write_text(json.dumps(records, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
