"""CLI outputs on the bundled samples, kept as golden copies in ``tests/golden/``.

They were taken before the outer layer was re-cut (issue 14), so that moving
code can be shown to change no output. Refresh them, when an output changes on
purpose, with ``python3 -m tests.golden_cases`` (and say why in the commit).
"""

from __future__ import annotations

import json
import sys
from typing import Any

from tests.cli import EXACT_MODEL, run
from tests.compare import Tolerance
from tests.conftest import ROOT

GOLDEN = ROOT / "tests" / "golden"

#: Fits stop at least-squares tolerances (xtol 1e-8 relative on positions of
#: ~0.1 m: 1e-9 m), reached by different iterates on other library versions and
#: CPUs; 1e-6 relative and 1 nm / 1 nrad absolute is far inside every sigma.
TOLERANCE = Tolerance(1e-6, 1e-9, "fits converge to their tolerances by other paths elsewhere")
#: With the calibration fitted (the default priors) the fits stop in flat valleys
#: (a latency of microseconds against a sigma of milliseconds) and each sigma comes
#: from the profile likelihood, chi2 differences of separate fits: 0.1 % and 1 um /
#: 1 us / 1 urad, still far inside every sigma.
PROFILED = Tolerance(
    1e-3, 1e-6, "fits with the calibration free stop in flat valleys; sigmas from chi2 differences"
)


def tolerance(name: str) -> Tolerance:
    """The tolerance of a golden case's numbers: PROFILED where the calibration is fitted."""
    args = CASES[name]
    fitted = args[0] in ("localize", "plan-grasp") and "--radius-sigma" not in args
    return PROFILED if fitted else TOLERANCE


_LOGS = {
    "one-finger-clover-wrapped": "clover",
    "one-finger-ellipse-clean": "ellipse",
    "one-finger-kidney-noisy": "kidney",
    "two-finger-ellipse-clean": "ellipse",
    "two-finger-kidney-noisy": "kidney",
}


def _cases() -> dict[str, list[str]]:
    cases: dict[str, list[str]] = {
        "shape-check": [
            "shape",
            "check",
            "--json",
            *sorted(f"shapes/{p.name}" for p in (ROOT / "shapes").glob("*.yaml")),
        ],
        "antipodal-kidney": ["antipodal", "shapes/kidney.yaml", "--json"],
        "antipodal-ellipse": ["antipodal", "shapes/ellipse.yaml", "--json", "--friction", "0.3"],
        "localize-marching-one-finger-kidney-noisy": [
            "localize",
            "sample_logs/one-finger-kidney-noisy.mcap",
            "--shape",
            "shapes/kidney.yaml",
            "--method",
            "marching",
        ],
        "localize-at-two-finger-kidney-noisy": [
            "localize",
            "sample_logs/two-finger-kidney-noisy.mcap",
            "--shape",
            "shapes/kidney.yaml",
            "--at",
            "0.1,1.5,2.9",
        ],
        "localize-at-no-limit-two-finger-kidney-noisy": [
            "localize",
            "sample_logs/two-finger-kidney-noisy.mcap",
            "--shape",
            "shapes/kidney.yaml",
            "--at",
            "0.1,1.5,2.9",
            "--max-candidates",
            "0",
        ],
        "localize-wrong-shape": [
            "localize",
            "sample_logs/one-finger-kidney-noisy.mcap",
            "--shape",
            "shapes/ellipse.yaml",
        ],
    }
    for log, shape in _LOGS.items():
        args = [f"sample_logs/{log}.mcap", "--shape", f"shapes/{shape}.yaml"]
        cases[f"info-{log}"] = ["info", "--json", f"sample_logs/{log}.mcap"]
        cases[f"localize-{log}"] = ["localize", *args]
        if log.startswith("two-finger"):
            cases[f"plan-grasp-{log}"] = ["plan-grasp", *args]
    # the papers' exact model (radii as stated): these outputs were taken before the
    # radius prior existed and must not change (issue 15); the default prior has its own
    for name, args in list(cases.items()):
        if args[0] == "localize":
            cases[name] = [
                *args,
                *EXACT_MODEL,
            ]
    for log in ("one-finger-kidney-noisy", "two-finger-kidney-noisy"):
        cases[f"localize-default-prior-{log}"] = [
            "localize",
            f"sample_logs/{log}.mcap",
            "--shape",
            "shapes/kidney.yaml",
        ]
    return cases


CASES = _cases()


def run_case(name: str) -> dict[str, Any]:
    """Run one case's command in-process from the repository root.

    Returns ``{"args", "exit_status", "stderr", "documents"}`` (stdout's JSON lines).
    """
    r = run(*CASES[name], cwd=ROOT)
    return {
        "args": CASES[name],
        "exit_status": r.returncode,
        "stderr": r.stderr.splitlines(),
        "documents": [json.loads(line) for line in r.stdout.splitlines() if line],
    }


def golden(name: str) -> dict[str, Any]:
    """The committed copy, as :func:`run_case` returns it."""
    doc: dict[str, Any] = json.loads((GOLDEN / f"{name}.json").read_text())
    return doc


def write_all() -> None:
    """Run every case and write its golden copy."""
    GOLDEN.mkdir(exist_ok=True)
    for name in CASES:
        body = run_case(name)
        (GOLDEN / f"{name}.json").write_text(json.dumps(body) + "\n")
        print(f"{name}: exit {body['exit_status']}", file=sys.stderr)


if __name__ == "__main__":
    write_all()
