"""The measurements behind issue 16's targets (used by ``benchmarks/run.py``).

Each function returns records ``{"name": ..., ...}`` named as the targets in
``benchmarks/targets.json`` are; ``run.py --check targets.json`` compares them.

* ``evaluate_exact``: :meth:`Profile.evaluate` per curve kind -- its fixed cost
  per call (one point, best of many) and its cost per point at M = 1000 and
  1e5 (random arc lengths over three turns: the worst case; a path's sorted
  arc lengths are cheaper), with the psi error found at construction.
* ``localize_one_finger_log`` / ``localize_two_finger_log`` /
  ``localize_no_fit_log``: :func:`tactloc.api.localize` in a warm process (the
  profile computed once per shape, as batches do) on simulated sample-sized
  logs -- with the noise stated and with none stated (estimated) -- and on
  logs that fit nowhere (localized against another shape); the median of
  nine interleaved rounds (five left the refusal's ratio to the answers,
  0.94 in instructions, anywhere in 0.86-1.05 here), the slowest variant counts.
* ``localize_command``: ``tactloc localize`` on the sample-sized sample logs
  as fresh processes, over ``import_dependencies`` (the slower log counts).
* ``batch_logs_per_second``: ``tactloc localize FOLDER --jobs J`` on the
  half-and-half mix of ``benchmarks/batch.py``, J = 1 and all cores (the best
  of three interleaved rounds each).
* ``read_per_message`` / ``info_long_log`` / ``localize_long_log``: the
  10-minute 1 kHz two-finger log of ``benchmarks/long_log.py``: CPU seconds
  per message of reading it (:func:`tactloc.io.recording.read_recording`),
  ``tactloc info`` and ``tactloc localize`` as fresh processes (wall seconds,
  peak RSS).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from tactloc.geometry.profile import Profile  # noqa: E402
from tactloc.io.shape_file import load_shape  # noqa: E402

SHAPES = ROOT / "shapes"
#: one bundled shape per curve kind
KINDS = {
    "spline": "kidney",
    "bspline": "nurbs-lobe",
    "ellipse": "ellipse",
    "limacon": "limacon",
    "polar": "clover",
}


def best_of(k: int, func: Callable[[], Any]) -> float:
    best = float("inf")
    for _ in range(k):
        t0 = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - t0)
    return best


def evaluate_records() -> list[dict[str, Any]]:
    """Fixed cost and cost per point of exact evaluation, per curve kind."""
    out = []
    rng = np.random.default_rng(16)
    for kind, name in KINDS.items():
        prof = Profile(load_shape(SHAPES / f"{name}.yaml").curve)
        one = np.array([0.3 * prof.perimeter])
        fixed = best_of(200, lambda one=one, prof=prof: prof.evaluate(one))
        per = {}
        for m in (1000, 100_000):
            s = rng.uniform(-prof.perimeter, 2 * prof.perimeter, m)
            sec = best_of(9 if m == 1000 else 5, lambda s=s, prof=prof: prof.evaluate(s))
            per[m] = (sec - fixed) / m
        out.append(
            {
                "name": "evaluate_exact",
                "curve": kind,
                "shape": name,
                "fixed_us": 1e6 * fixed,
                "ns_per_point": 1e9 * max(per.values()),
                "ns_per_point_1000": 1e9 * per[1000],
                "ns_per_point_100000": 1e9 * per[100_000],
                "psi_error": prof.psi_error,
                "fast": prof.psi_error <= 1e-10,
            }
        )
    return out


def _log_scenarios() -> dict[str, dict[str, Any]]:
    """Sample-sized logs on the kidney: one finger 3 s, two fingers 5 s, noise stated."""
    noise = {"u": 0.004, "angle": 0.0005}
    base: dict[str, Any] = {
        "shape": str(SHAPES / "kidney.yaml"),
        "rates": {"contact": 100, "angle": 250},
        "noise": noise,
        "jitter": 0.0005,
        "seed": 3,
    }
    one = {
        **base,
        "duration": 3.0,
        "fingers": [{"radius": 0.006, "start": {"fraction": 0.2}, "omega": 2.0}],
    }
    two = {
        **base,
        "duration": 5.0,
        "object": {"free": True, "omega": 0.2},
        "fingers": [
            {
                "radius": 0.006,
                "start": {"fraction": 0.1},
                "omega": [[0, 1.5], [2.5, 2.2], [5, 1.5]],
            },
            {"radius": 0.005, "start": {"fraction": 0.6}, "omega": -1.8},
        ],
    }
    return {
        "one": one,
        "one-unstated": {**one, "errors": {"stated_noise": "none"}},
        "two": two,
        "two-unstated": {**two, "errors": {"stated_noise": "none"}},
    }


def per_log_records(repeats: int = 9) -> list[dict[str, Any]]:
    """Warm in-process localization of sample-sized logs (answers and refusals)."""
    from tactloc.api import localize, simulate_log
    from tactloc.errors import TactlocError

    kidney = SHAPES / "kidney.yaml"
    other = SHAPES / "limacon.yaml"
    profiles = {p: Profile(load_shape(p).curve) for p in (kidney, other)}
    statuses: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        logs = {}
        for name, doc in _log_scenarios().items():
            logs[name] = Path(tmp) / f"{name}.mcap"
            simulate_log(doc, logs[name])
        jobs = {name: (path, kidney) for name, path in logs.items()}
        jobs["one-no-fit"] = (logs["one"], other)
        jobs["two-no-fit"] = (logs["two"], other)

        def run(path: Path, shape: Path) -> int:
            try:
                localize(path, shape, profile=profiles[shape])
            except TactlocError as exc:
                return exc.exit_status
            return 0

        for path, shape in jobs.values():
            run(path, shape)  # warm: imports, caches
        runs: dict[str, list[float]] = {name: [] for name in jobs}
        for _ in range(repeats):  # interleaved: a shared machine's drift falls on all alike
            for name, (path, shape) in jobs.items():
                t0 = time.perf_counter()
                statuses[name] = run(path, shape)
                runs[name].append(time.perf_counter() - t0)
        times = {name: statistics.median(r) for name, r in runs.items()}
    answers = max(times["one"], times["one-unstated"], times["two"], times["two-unstated"])
    return [
        {
            "name": "localize_one_finger_log",
            "seconds": max(times["one"], times["one-unstated"]),
            "variants": {k: times[k] for k in ("one", "one-unstated")},
            "exit": {k: statuses[k] for k in ("one", "one-unstated")},
        },
        {
            "name": "localize_two_finger_log",
            "seconds": max(times["two"], times["two-unstated"]),
            "variants": {k: times[k] for k in ("two", "two-unstated")},
            "exit": {k: statuses[k] for k in ("two", "two-unstated")},
        },
        {
            "name": "localize_no_fit_log",
            "seconds": max(times["one-no-fit"], times["two-no-fit"]),
            "variants": {k: times[k] for k in ("one-no-fit", "two-no-fit")},
            "exit": {k: statuses[k] for k in ("one-no-fit", "two-no-fit")},
            "ratio_to_answers": max(times["one-no-fit"], times["two-no-fit"]) / answers,
        },
    ]


#: What `tactloc localize` imports from its dependencies (the CLI imports no more).
DEPENDENCY_IMPORTS = (
    "import numpy, scipy.interpolate, scipy.optimize, scipy.special, scipy.spatial, "
    "mcap.stream_reader, mcap.writer, msgspec.json, yaml, click"
)


def command_records(repeats: int = 7) -> list[dict[str, Any]]:
    """``tactloc localize`` on each sample-sized sample log as a fresh process, over the
    import of its dependencies (best of ``repeats`` each).

    The runs are interleaved (each round runs the import baseline, then each command),
    so that a shared machine's drift over the measurement falls on all of them alike.
    """
    # tactloc's own bytecode compiled first, as the dependencies' is (pip compiles what
    # it installs; an editable install or PYTHONDONTWRITEBYTECODE=1, set on some
    # machines, would otherwise have every run compile tactloc's sources: 0.8-1.2 s more)
    import compileall

    compileall.compile_dir(str(ROOT / "src" / "tactloc"), quiet=1)
    cmds = {"import_dependencies": [sys.executable, "-c", DEPENDENCY_IMPORTS]}
    for log in ("one-finger-kidney-noisy", "two-finger-kidney-noisy"):
        path = ROOT / "sample_logs" / f"{log}.mcap"
        cmds[log] = [
            sys.executable, "-m", "tactloc.cli", "localize", str(path),
            "--shape", str(SHAPES / "kidney.yaml"),
        ]  # fmt: skip
    for cmd in cmds.values():  # warm: the profile cache, the OS's file cache
        subprocess.run(cmd, check=True, capture_output=True)
    best = dict.fromkeys(cmds, float("inf"))
    for _ in range(repeats):
        for name, cmd in cmds.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True)
            best[name] = min(best[name], time.perf_counter() - t0)
    imports = best.pop("import_dependencies")
    return [
        {"name": "import_dependencies", "seconds": imports},
        {
            "name": "localize_command",
            "seconds": max(best.values()),
            "variants": best,
            "ratio_to_imports": max(best.values()) / imports,
        },
    ]


def batch_records(count: int = 80, rounds: int = 3) -> list[dict[str, Any]]:
    """Logs per second of ``tactloc localize FOLDER`` with 1 and all cores (the best of
    ``rounds``, the two interleaved so that the machine's drift falls on both alike)."""
    from batch import scenario

    from tactloc.api import simulate_log
    from tactloc.batch import default_jobs

    rng = np.random.default_rng(5)
    jobs_all = default_jobs()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "logs"
        folder.mkdir()
        for k in range(count):
            doc = scenario(k, rng)
            doc["shape"] = str(SHAPES / "kidney.yaml")
            simulate_log(doc, folder / f"log{k:03d}.mcap")
        rates = dict.fromkeys(sorted({1, jobs_all}), 0.0)
        for _ in range(rounds):
            for jobs in rates:
                out = Path(tmp) / f"out{jobs}.jsonl"
                cmd = [
                    sys.executable, "-m", "tactloc.cli", "localize", str(folder),
                    "--shape", str(SHAPES / "kidney.yaml"), "--jobs", str(jobs), "-o", str(out),
                ]  # fmt: skip
                t0 = time.perf_counter()
                subprocess.run(cmd, capture_output=True, check=False)
                rates[jobs] = max(rates[jobs], count / (time.perf_counter() - t0))
    return [
        {
            "name": "batch_logs_per_second",
            "logs": count,
            "per_core": rates[1],
            "all_cores": rates[jobs_all],
            "cores": jobs_all,
            "speedup": rates[jobs_all] / rates[1],
        }
    ]


def long_log_records(path: Path | None = None) -> list[dict[str, Any]]:
    """Reading, ``info`` and ``localize`` on the 10-minute 1 kHz two-finger log."""
    import long_log

    from tactloc.api import simulate_log
    from tactloc.io.recording import read_recording

    with tempfile.TemporaryDirectory() as tmp:
        log = path
        if log is None or not log.exists():
            log = path or Path(tmp) / "long.mcap"
            simulate_log(long_log.scenario(10.0, 1000.0), log, shape=SHAPES / "kidney.yaml")
        from tactloc.io.mcap_stream import blocks

        t0 = time.process_time()
        with open(log, "rb") as fh:
            for _ in blocks(fh, str(log), []):  # decompression and CRCs alone: the floor
                pass
        floor = time.process_time() - t0
        t0 = time.process_time()
        rec = read_recording(log)
        cpu = time.process_time() - t0
        messages = sum(len(f.u) + len(f.angle) for f in rec.fingers)
        tactloc = [sys.executable, "-m", "tactloc.cli"]
        info_s, info_mb = long_log.run_child([*tactloc, "info", str(log)])
        shape = str(SHAPES / "kidney.yaml")
        out = Path(tmp) / "long.json"
        cmd = [*tactloc, "localize", str(log), "--shape", shape, "-o", str(out)]
        loc_s, loc_mb = long_log.run_child(cmd)
        z = _truth_z(json.loads(out.read_text()), rec, SHAPES / "kidney.yaml")
        size = log.stat().st_size
    return [
        {
            "name": "read_per_message",
            "us": 1e6 * cpu / messages,
            "floor_us": 1e6 * floor / messages,
            "messages": messages,
            "log_mb": size / 2**20,
        },
        {"name": "info_long_log", "seconds": info_s, "peak_rss_mb": info_mb},
        {"name": "localize_long_log", "seconds": loc_s, "peak_rss_mb": loc_mb, "truth_z": z},
    ]


def _truth_z(doc: dict[str, Any], log: Any, shape: Path) -> float:
    """The best candidate's worst finger error over its sigma_s, against the log's truth."""
    perimeter = Profile(load_shape(shape).curve).perimeter
    t_ns = doc["t_ref_ns"] + doc["t_end"] * 1e9
    worst = 0.0
    for k in doc["candidates"][0]["contacts"]:
        s = log.ground_truth.contact_at(k["finger"], t_ns, perimeter)
        d = (k["s_end"] - s + perimeter / 2) % perimeter - perimeter / 2
        worst = max(worst, abs(d) / k["sigma_s"])
    return worst


def check(records: list[dict[str, Any]], targets: dict[str, Any]) -> list[str]:
    """The targets missed: each target is ``{name: {field: {"max": x} or {"min": x}}}``,
    and holds for every record of that name; a name without records is a miss."""
    missed = []
    for name, fields in targets.items():
        if name.startswith("_"):
            continue
        recs = [r for r in records if r.get("name") == name]
        if not recs:
            missed.append(f"{name}: not measured")
            continue
        for r in recs:
            label = name + (f" ({r['curve']})" if "curve" in r else "")
            for field, bound in fields.items():
                value = r.get(field)
                if value is None:
                    missed.append(f"{label}: no `{field}`")
                elif "max" in bound and value > bound["max"]:
                    missed.append(f"{label}: {field} {value:.4g} > {bound['max']:g}")
                elif "min" in bound and value < bound["min"]:
                    missed.append(f"{label}: {field} {value:.4g} < {bound['min']:g}")
    return missed


def cpu_count() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
