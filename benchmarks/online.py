#!/usr/bin/env python3
"""The online localizer (issue 19): what an update costs, and where the last one ends.

Usage::

    python benchmarks/online.py [--logs NAME ...] [--modes sync background] [--json FILE] [--check]

Each log is replayed as a 100 Hz loop would deliver it (every sample of the
last 10 ms in one :meth:`tactloc.Localizer.update`; the bundled logs hold one
sample per stream per 10 ms), then :meth:`~tactloc.Localizer.finish`. Modes:

* ``sync``: the searches run in the update that needs one; the replay runs as
  fast as it can (no sleeping): what each update costs of CPU.
* ``background``: the searches run in the worker process; the replay is paced
  in real time (each update at its log time), as on the robot.

Records (``--json``), one per log and mode, ``name = online_update``: the
median, 99th percentile and largest update time after the first solve (ms),
the same 99th percentile over the updates that ran no search (``p99 -srch``),
the searches run, when the state first became ``unique`` (s), and the final
candidates' largest distance from ``tactloc localize``'s on the whole log, in
its sigma_s. ``--check`` exits 1 when a background record misses the issue's
targets (:data:`TARGETS`).

Machines here are shared and noisy: the medians move by tens of percent from
run to run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from tactloc.api import localize  # noqa: E402
from tactloc.geometry.profile import Profile  # noqa: E402
from tactloc.io.log_file import read_log  # noqa: E402
from tactloc.io.shape_file import load_shape  # noqa: E402
from tactloc.localize.online import Localizer, samples_of  # noqa: E402

LOGS = {
    "two-finger-kidney-noisy": "kidney",
    "two-finger-ellipse-clean": "ellipse",
    "one-finger-kidney-noisy": "kidney",
    "one-finger-clover-wrapped": "clover",
}
#: Issue 19's targets for the two-finger logs, in the background mode (the robot's).
TARGETS = {"median_ms": 1.0, "p99_ms": 5.0, "final_sigmas": 1e-3}
PERIOD_NS = 10_000_000


def _batches(samples: list[Any]) -> list[tuple[int, list[Any]]]:
    out: list[tuple[int, list[Any]]] = []
    t0 = samples[0].t_ns
    for s in samples:
        k = (s.t_ns - t0) // PERIOD_NS
        if not out or out[-1][0] != k:
            out.append((k, []))
        out[-1][1].append(s)
    return out


def replay(name: str, shape: str, mode: str) -> dict[str, Any]:
    path = ROOT / "sample_logs" / f"{name}.mcap"
    log = read_log(path)
    profile = Profile(load_shape(ROOT / "shapes" / f"{shape}.yaml").curve)
    whole = localize(path, ROOT / "shapes" / f"{shape}.yaml", profile=profile).result
    online = Localizer(profile, log.setup, background=mode == "background")
    times: list[tuple[float, bool]] = []
    searched: list[bool] = []
    unique_at = None
    start = time.perf_counter()
    for k, batch in _batches(samples_of(log)):
        if mode == "background":
            time.sleep(max(0.0, start + k * PERIOD_NS / 1e9 - time.perf_counter()))
        following = bool(online._followers) or online.state in ("unique", "ambiguous")
        searches = online.searches
        t0 = time.perf_counter()
        state = online.update(batch)
        times.append((time.perf_counter() - t0, following))
        searched.append(online.searches != searches)
        if state == "unique" and unique_at is None:
            unique_at = online.t
    t0 = time.perf_counter()
    final = online.finish()
    finish = time.perf_counter() - t0
    after = np.array([dt for dt, f in times if f]) * 1e3
    quiet = np.array([dt for (dt, f), s in zip(times, searched, strict=True) if f and not s]) * 1e3
    worst = float("inf")
    if final is not None and len(final.candidates) == len(whole.candidates):
        # matched by place, not rank: symmetric twins tie, and ties may order either way
        p = profile.perimeter

        def apart(ca: Any, cb: Any) -> float:
            return max(
                abs((a.s_end - b.s_end + p / 2) % p - p / 2) / b.sigma_s
                for a, b in zip(ca.contacts, cb.contacts, strict=True)
            )

        worst = max(min(apart(ca, cb) for cb in whole.candidates) for ca in final.candidates)
    return {
        "name": "online_update",
        "log": name,
        "mode": mode,
        "updates": len(times),
        "updates_after_first_solve": int(after.size),
        "median_ms": float(np.median(after)) if after.size else None,
        "p99_ms": float(np.percentile(after, 99)) if after.size else None,
        "max_ms": float(after.max()) if after.size else None,
        "p99_no_search_ms": float(np.percentile(quiet, 99)) if quiet.size else None,
        "searches": online.searches,
        "unique_at_s": unique_at,
        "finish_ms": 1e3 * finish,
        "final_state": online.state,
        "final_sigmas": worst,
    }


def continuation(name: str, shape: str, tmp: Path) -> dict[str, Any]:
    """``--prior``: the second half of a log localized alone and as a continuation of the
    first half's localization (best of 3 each, warm): the time, the candidates, and the
    continuation's distance from the whole log's localization in its sigma_s."""
    import dataclasses
    import json as _json

    from tactloc.io.log_file import write_log
    from tactloc.io.results import localization_to_json
    from tactloc.series import TimeSeries

    log = read_log(ROOT / "sample_logs" / f"{name}.mcap")
    split = int(log.t_ref_ns + 0.6 * (log.t_end_ns - log.t_ref_ns))

    def cut(a: int, b: int) -> Any:
        def part(x: Any) -> TimeSeries:
            m = (x.t_ns >= a) & (x.t_ns < b)
            return TimeSeries(x.t_ns[m], x.value[m])

        fingers = tuple(
            dataclasses.replace(f, u=part(f.u), angle=part(f.angle), lost=()) for f in log.fingers
        )
        return dataclasses.replace(log, fingers=fingers, ground_truth=None, reference_ns=None)

    first, rest = tmp / f"{name}-a.mcap", tmp / f"{name}-b.mcap"
    write_log(cut(log.t_ref_ns, split), first)
    write_log(cut(split + 20_000_000, log.t_end_ns + 1), rest)
    shape_path = ROOT / "shapes" / f"{shape}.yaml"
    profile = Profile(load_shape(shape_path).curve)
    prior = tmp / f"{name}-a.json"
    earlier = localize(first, shape_path, profile=profile)
    prior.write_text(_json.dumps(localization_to_json(earlier)))

    def best(**kw: Any) -> tuple[float, Any]:
        out, times = None, []
        for _ in range(3):
            t0 = time.perf_counter()
            out = localize(rest, shape_path, profile=profile, **kw).result
            times.append(time.perf_counter() - t0)
        return min(times), out

    t_alone, alone = best(max_candidates=None)
    t_prior, cont = best(prior=prior)
    whole = localize(ROOT / "sample_logs" / f"{name}.mcap", shape_path, profile=profile).result
    apart = max(
        abs(a.s_end - b.s_end) / b.sigma_s
        for a, b in zip(cont.candidates[0].contacts, whole.candidates[0].contacts, strict=True)
    )
    return {
        "name": "continuation",
        "log": name,
        "seconds_alone": t_alone,
        "seconds_with_prior": t_prior,
        "ratio": t_prior / t_alone,
        "candidates_alone": len(alone.candidates),
        "candidates_with_prior": len(cont.candidates),
        "from_whole_sigmas": apart,
    }


SHAPES_HONESTY = ["kidney", "ellipse", "nurbs-lobe", "cam", "clover", "limacon"]


def honesty(trials: int, seed: int) -> list[dict[str, Any]]:
    """Seeded random rolls (one finger, or two on a turning object; bundled shapes; noise
    u 0.003, angle 0.0005 rad), replayed at 100 Hz: whenever the state is ``unique``, how
    far the one candidate is from the truth at that instant, in its sigma_s. A confident
    wrong answer would be a large z while ``unique``."""
    import tempfile

    from tactloc.api import simulate_log

    rng = np.random.default_rng(seed)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(trials):
            name = SHAPES_HONESTY[k % len(SHAPES_HONESTY)]
            two = k % 2 == 1
            shape_path = str(ROOT / "shapes" / f"{name}.yaml")

            def speed() -> float:
                return float(rng.choice([-1.0, 1.0]) * rng.uniform(1.2, 2.2))

            fingers = [
                {"radius": 0.006, "start": {"fraction": float(rng.uniform(0, 1))}, "omega": speed()}
            ]
            obj: dict[str, Any] = {}
            if two:
                fingers = [
                    {
                        "radius": 0.006,
                        "start": {"fraction": float(rng.uniform(0, 0.3))},
                        "omega": speed(),
                    },
                    {
                        "radius": 0.005,
                        "start": {"fraction": float(rng.uniform(0.45, 0.75))},
                        "omega": speed(),
                    },
                ]
                obj = {"object": {"free": True, "omega": float(rng.uniform(-0.5, 0.5))}}
            doc = {
                "shape": shape_path, "duration": 3.0, **obj, "fingers": fingers,
                "noise": {"u": 0.003, "angle": 0.0005}, "seed": int(rng.integers(1_000_000)),
            }  # fmt: skip
            path = Path(tmp) / f"t{k}.mcap"
            try:
                simulate_log(doc, path)
            except Exception as exc:  # an impossible random scenario (disks meet): skip
                out.append({"name": "online_honesty", "shape": name, "skipped": str(exc)[:120]})
                continue
            log = read_log(path)
            profile = Profile(load_shape(shape_path).curve)
            p = profile.perimeter
            online = Localizer(profile, log.setup)
            zs: list[float] = []
            for _, batch in _batches(samples_of(log)):
                if online.update(batch) != "unique":
                    continue
                t_ns = log.t_ref_ns + (online.t or 0.0) * 1e9
                assert log.ground_truth is not None
                for c in online.candidates[0].contacts:
                    truth = log.ground_truth.contact_at(c.finger, t_ns, p)
                    zs.append(abs((c.s_end - truth + p / 2) % p - p / 2) / c.sigma_s)
            online.finish()
            out.append({
                "name": "online_honesty", "shape": name, "fingers": 2 if two else 1,
                "final_state": online.state, "unique_updates": len(zs) // (2 if two else 1),
                "max_z_while_unique": max(zs) if zs else None, "searches": online.searches,
            })  # fmt: skip
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--logs", nargs="*", default=list(LOGS))
    ap.add_argument("--modes", nargs="*", default=["sync", "background"])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--check", action="store_true")
    ap.add_argument(
        "--honesty", type=int, default=0, metavar="N",
        help="also N seeded random rolls: how far a unique candidate is from the truth",
    )  # fmt: skip
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    records = [replay(name, LOGS[name], mode) for name in args.logs for mode in args.modes]
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        conts = [
            continuation(n, LOGS[n], Path(tmp)) for n in args.logs if n.endswith("kidney-noisy")
        ]
    head = (
        f"{'log':28s} {'mode':10s} {'upd':>5s} {'median ms':>9s} {'p99 ms':>7s} {'max ms':>7s} "
        f"{'p99 -srch':>9s} {'searches':>8s} {'unique at':>9s} {'finish ms':>9s} "
        f"{'final/sigma':>11s}"
    )
    print(head)
    for r in records:
        print(
            f"{r['log']:28s} {r['mode']:10s} {r['updates_after_first_solve']:5d} "
            f"{r['median_ms']:9.3f} {r['p99_ms']:7.2f} {r['max_ms']:7.1f} "
            f"{r['p99_no_search_ms']:9.2f} {r['searches']:8d} "
            f"{r['unique_at_s'] or float('nan'):9.2f} {r['finish_ms']:9.1f} "
            f"{r['final_sigmas']:11.2e}"
        )
    print()
    print(f"{'continued log (second 40%)':28s} {'alone s':>8s} {'prior s':>8s} {'ratio':>6s} "
          f"{'cands alone':>11s} {'with prior':>10s} {'from whole/sigma':>16s}")  # fmt: skip
    for c in conts:
        print(
            f"{c['log']:28s} {c['seconds_alone']:8.3f} {c['seconds_with_prior']:8.3f} "
            f"{c['ratio']:6.2f} {c['candidates_alone']:11d} {c['candidates_with_prior']:10d} "
            f"{c['from_whole_sigmas']:16.3f}"
        )
    honest = honesty(args.honesty, args.seed) if args.honesty else []
    if honest:
        print()
        print(
            f"{'random roll':14s} {'fingers':>7s} {'final':>12s} {'unique upd':>10s} {'max z':>7s}"
        )
        for h in honest:
            if "skipped" in h:
                print(f"{h['shape']:14s} skipped: {h['skipped']}")
                continue
            z = h["max_z_while_unique"]
            print(
                f"{h['shape']:14s} {h['fingers']:7d} {h['final_state']:>12s} "
                f"{h['unique_updates']:10d} {z if z is not None else float('nan'):7.2f}"
            )
        zs = [h["max_z_while_unique"] for h in honest if h.get("max_z_while_unique") is not None]
        print(f"largest z while unique: {max(zs):.2f} over {len(zs)} rolls that became unique")
    if args.json:
        args.json.write_text(json.dumps(records + conts + honest, indent=1) + "\n")
    if args.check:
        missed = [
            (r["log"], key, r[key], bound)
            for r in records
            if r["mode"] == "background" and r["log"].startswith("two-finger")
            for key, bound in TARGETS.items()
            if r[key] is None or r[key] > bound
        ]
        for m in missed:
            print(f"MISSED {m[0]}: {m[1]} = {m[2]} > {m[3]}")
        return 1 if missed else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
