"""Calibration files (``docs/calibration.md``): a hand's effective radii and latencies, YAML.

Written by ``tactloc calibrate``, read by ``--calibration`` and topic maps'
``calibration:``. Format 1::

    kind: calibration
    format: 1
    tactloc_version: 0.1.0
    shape: kidney
    fingers:
      - radius: 0.006              # nominal, as the logs state it (m)
        radius_effective: 0.00618  # r (1 + eps) (m)
        radius_error: 0.03         # eps
        radius_error_sigma: 0.0012
        contact_latency: 0.012     # s (optional: only where the logs' speeds changed)
        contact_latency_sigma: 0.0009
        logs: 10
        scatter: 1.1
    logs: [a.mcap, ...]
    skipped: [{log: c.mcap, reason: "..."}]
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from tactloc import __version__
from tactloc.errors import CalibrationError
from tactloc.io.fields import Fields
from tactloc.io.files import read_text
from tactloc.io.output import atomic_output
from tactloc.io.shape_file import safe_yaml_load
from tactloc.localize.calibration import FingerCalibration, HandCalibration

__all__ = [
    "CALIBRATION_FORMAT",
    "calibration_to_doc",
    "load_calibration",
    "parse_calibration",
    "write_calibration",
]

#: The calibration file format this version writes and reads.
CALIBRATION_FORMAT = 1
#: Largest calibration file read (a few fingers and a list of logs).
MAX_CALIBRATION_BYTES = 1024 * 1024

_TOP = {"kind", "format", "tactloc_version", "shape", "fingers", "logs", "skipped"}
_FINGER = {
    "radius",
    "radius_effective",
    "radius_error",
    "radius_error_sigma",
    "contact_latency",
    "contact_latency_sigma",
    "logs",
    "scatter",
}


def calibration_to_doc(cal: HandCalibration) -> dict[str, Any]:
    """The calibration as a format-1 document (plain types, for YAML or JSON)."""
    fingers = []
    for f in cal.fingers:
        d: dict[str, Any] = {
            "radius": f.radius,
            "radius_effective": f.radius_effective,
            "radius_error": f.radius_error,
            "radius_error_sigma": f.radius_error_sigma,
        }
        if f.latency is not None:
            d["contact_latency"] = f.latency
            d["contact_latency_sigma"] = f.latency_sigma
        d["logs"] = f.logs
        d["scatter"] = f.scatter
        fingers.append(d)
    return {
        "kind": "calibration",
        "format": CALIBRATION_FORMAT,
        "tactloc_version": __version__,
        "shape": cal.shape,
        "fingers": fingers,
        "logs": list(cal.logs),
        "skipped": [{"log": a, "reason": b} for a, b in cal.skipped],
    }


def write_calibration(cal: HandCalibration, path: str | Path) -> None:
    """Write ``cal`` to ``path`` as YAML (atomically: never a half-written file)."""
    text = yaml.safe_dump(calibration_to_doc(cal), sort_keys=False, default_flow_style=None)
    with atomic_output(path) as out:
        out.write(text)


def parse_calibration(doc: Any, source: str) -> HandCalibration:
    """Validate a calibration document.

    Raises
    ------
    CalibrationError
        Naming the field, its value and what would be valid.
    """
    ctx = Fields(source, CalibrationError)
    d = ctx.mapping("", doc, _TOP)
    if d.get("kind") != "calibration":
        raise ctx.error("kind", d.get("kind"), "must be 'calibration' (a `tactloc calibrate` file)")
    if d.get("format") != CALIBRATION_FORMAT:
        raise ctx.error("format", d.get("format"), f"must be {CALIBRATION_FORMAT}")
    fingers_doc = d.get("fingers")
    if not isinstance(fingers_doc, list) or len(fingers_doc) not in (1, 2):
        raise ctx.error("fingers", fingers_doc, "must be a list of 1 or 2 fingers")
    fingers = []
    for i, fd in enumerate(fingers_doc):
        w = f"fingers[{i}]"
        f = ctx.mapping(w, fd, _FINGER)
        ctx.require(w, f, ("radius", "radius_error", "radius_error_sigma"))
        radius = ctx.number(f"{w}.radius", f["radius"], 0.0, strict=True)
        error = ctx.number(f"{w}.radius_error", f["radius_error"])
        if not -0.5 < error < 0.5:
            raise ctx.error(f"{w}.radius_error", f["radius_error"], "must lie in (-0.5, 0.5)")
        sigma = ctx.number(f"{w}.radius_error_sigma", f["radius_error_sigma"], 0.0, strict=True)
        latency = sd = None
        if "contact_latency" in f:
            latency = ctx.number(f"{w}.contact_latency", f["contact_latency"])
            if abs(latency) >= 1:
                raise ctx.error(f"{w}.contact_latency", latency, "must be seconds below 1")
            ctx.require(w, f, ("contact_latency_sigma",))
            sd = ctx.number(f"{w}.contact_latency_sigma", f["contact_latency_sigma"], 0.0)
        fingers.append(
            FingerCalibration(
                radius=radius,
                radius_error=error,
                radius_error_sigma=sigma,
                latency=latency,
                latency_sigma=sd,
                logs=int(f.get("logs", 0)) if isinstance(f.get("logs", 0), int) else 0,
                scatter=float(f.get("scatter", 1.0)),
            )
        )
    logs = d.get("logs", [])
    skipped = d.get("skipped", [])
    return HandCalibration(
        fingers=tuple(fingers),
        shape=str(d["shape"]) if d.get("shape") else None,
        logs=tuple(str(x) for x in logs) if isinstance(logs, list) else (),
        skipped=tuple(
            (str(x.get("log", "")), str(x.get("reason", "")))
            for x in (skipped if isinstance(skipped, list) else [])
            if isinstance(x, dict)
        ),
        source=source,
    )


def load_calibration(path: str | Path) -> HandCalibration:
    """Read and validate a calibration file.

    Raises
    ------
    CalibrationError
    """
    text = read_text(path, "calibration", CalibrationError, MAX_CALIBRATION_BYTES)
    return parse_calibration(safe_yaml_load(text, str(path), CalibrationError), str(path))
