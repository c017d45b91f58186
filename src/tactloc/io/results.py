"""Every result kind to JSON and back (typed both ways).

The formats are documented in ``docs/results.md`` (with the rule for extending
them); :mod:`tactloc.io.output` adds ``kind``/``tactloc_version`` and writes files.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from collections.abc import Sequence

    from tactloc.geometry.features import Features
    from tactloc.grasp.antipodal import AntipodalPair
    from tactloc.io.shape_file import Shape
    from tactloc.localize.advice import Advice, RollOption
    from tactloc.localize.result import Candidate, Family, Fitted, LastReading, Localization
    from tactloc.reports import (
        AdviceReport,
        AdvisedRolls,
        FollowUpdate,
        LocalizationReport,
        PlanReport,
        Recognition,
    )
    from tactloc.series import TactileLog

__all__ = [
    "RECOGNITION_FORMAT",
    "advice_to_json",
    "advised_rolls",
    "antipodal_to_json",
    "follow_to_json",
    "json_document",
    "localization_from_json",
    "localization_to_json",
    "log_info_to_json",
    "plan_from_json",
    "plan_to_json",
    "read_localization",
    "read_plan",
    "recognition_to_json",
    "shape_to_json",
]


# --- typed results <-> JSON ----------------------------------------------------------

#: The result formats this version writes (and reads); see docs/results.md.
LOCALIZATION_FORMAT = 1
PLAN_FORMAT = 1
NEXT_ROLL_FORMAT = 1
RECOGNITION_FORMAT = 1


def json_document(text: str, source: str | Path) -> Any:
    """Parse a result document; ResultError naming ``source`` and the place when it is not JSON."""
    from tactloc.errors import ResultError

    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultError(
            f"{source}: not a JSON document ({exc.msg} at line {exc.lineno})"
        ) from None


def _about(report: LocalizationReport) -> dict[str, Any]:
    """What a localization's documents start with: the log and the outline."""
    return {
        "log": report.log,
        "shape": report.shape,
        "shape_sha256": report.shape_sha256,
        "perimeter": report.perimeter,
    }


def localization_to_json(report: LocalizationReport) -> dict[str, Any]:
    """The ``kind: localization`` document (``docs/results.md``)."""
    loc = report.result
    return {
        "kind": "localization",
        "format": LOCALIZATION_FORMAT,
        **_about(report),
        "fingers": loc.fingers,
        "object_free": loc.object_free,
        "t_ref_ns": loc.t_ref_ns,
        "t_start": loc.t_start,
        "t_end": loc.t_end,
        "readings": loc.readings,
        **({"rolled": list(loc.rolled)} if loc.rolled else {}),
        "consistent_until": loc.consistent_until,
        "method": loc.method,
        "noise": {"u": loc.noise.u, "angle": loc.noise.angle, "source": loc.noise.source},
        **(
            {"radius_prior": {"sigma": list(loc.radius_sigma), "source": loc.radius_sigma_source}}
            if loc.radius_sigma
            else {}
        ),
        **(
            {
                "latency_prior": {
                    "mean": list(loc.latency),
                    "sigma": list(loc.latency_sigma),
                    "source": loc.latency_source,
                }
            }
            if loc.latency_sigma
            else {}
        ),
        **(
            {"u_gain_prior": {"sigma": list(loc.gain_sigma), "source": loc.gain_source}}
            if loc.gain_sigma
            else {}
        ),
        "ambiguous": loc.ambiguous,
        **_last_to_json(loc),
        "candidates": [_candidate_to_json(c) for c in loc.candidates],
        **({"advice": advice_block(report.advice)} if report.advice is not None else {}),
        "notes": list(report.notes),
    }


def follow_to_json(update: FollowUpdate) -> dict[str, Any]:
    """One line of ``localize --follow``: a ``kind: localization`` document with the
    online fields ``t``, ``state``, ``final`` (and ``reason``, ``lost_at`` when known)."""
    return {
        **localization_to_json(update.report),
        "t": update.t,
        "state": update.state,
        "final": update.final,
        "reason": update.reason,
        "lost_at": update.lost_at,
    }


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _option_to_json(o: RollOption) -> dict[str, Any]:
    rolls = [
        {
            "finger": r.finger,
            "direction": r.direction,
            "length_m": abs(r.length),
            "delta_u_rad": r.delta_u,
            "finger_rotation_rad_by_candidate": list(r.finger_rotation),
        }
        for r in o.rolls
    ]
    return {
        "finger": o.finger,
        **({k: v for k, v in rolls[0].items() if k != "finger"} if len(rolls) == 1 else {}),
        "rolls": rolls,
        "min_separation_sigma": _finite(o.min_separation_sigma),
        "separates_all": o.separates_all,
        "disks_meet": o.disks_meet,
    }


def advice_block(advice: Advice, shapes: Sequence[str] = ()) -> dict[str, Any]:
    """The advice's fields (``docs/results.md``, "Next roll"): the body of a ``next_roll``
    document, and a localization's ``advice`` with ``--advise``; with ``shapes`` (the
    names of a recognition's fitting shapes) each candidate and pair names its shape."""

    def named(g: int) -> dict[str, Any]:
        return {"shape": shapes[g]} if advice.candidate_shapes and shapes else {}

    best = advice.best
    return {
        "separation": advice.separation,
        "sigma_theta": advice.sigma_theta,
        "max_roll": advice.max_roll,
        "disk_gap_m": advice.disk_gap,
        "symmetry": {
            "order": advice.symmetry.order,
            "shift_m": advice.symmetry.shift,
            "independent": advice.symmetry.independent,
        },
        "candidates": [
            {
                **named(advice.candidate_shapes[k] if advice.candidate_shapes else 0),
                "index": i,
                "s_end": list(ends),
            }
            for k, (i, ends) in enumerate(
                zip(advice.candidates, advice.candidate_ends, strict=True)
            )
        ],
        "best": _option_to_json(best) if best is not None else None,
        "options": [_option_to_json(o) for o in advice.options],
        **(
            {"best_single_finger": _option_to_json(advice.best_single_finger)}
            if advice.best_single_finger is not None
            else {}
        ),
        "unseparated": [
            {
                "candidates": list(p.candidates),
                **({"shapes": [shapes[g] for g in p.shapes]} if p.shapes and shapes else {}),
                "reason": p.reason,
                **({"shift_m": p.shift} if p.shift is not None else {}),
                **(
                    {"finger_shifts_m": list(p.finger_shifts)}
                    if p.finger_shifts is not None
                    else {}
                ),
                **(
                    {"separation_sigma": _finite(p.separation_sigma)}
                    if p.separation_sigma is not None
                    else {}
                ),
            }
            for p in advice.unseparated
        ],
        "summary": advice.summary(),
        "notes": list(advice.notes),
    }


def advice_to_json(report: AdviceReport) -> dict[str, Any]:
    """The ``kind: next_roll`` document (``docs/results.md``)."""
    loc = report.localization
    return {
        "kind": "next_roll",
        "format": NEXT_ROLL_FORMAT,
        **_about(loc),
        "fingers": loc.result.fingers,
        "object_free": loc.result.object_free,
        "t_ref_ns": loc.result.t_ref_ns,
        "t_end": loc.result.t_end,
        **({"refusal": report.refusal} if report.refusal is not None else {}),
        **advice_block(report.advice),
    }


def _fitted_to_json(c: Candidate) -> dict[str, Any]:
    """``offset`` and ``parameters`` (docs/results.md), when the candidate has them."""
    f = c.fitted
    if f is None:
        return {}
    offsets = [v for n, v in zip(f.names, f.values, strict=True) if n.startswith("offset")]
    return {
        **({"offset": offsets[0] if len(offsets) == 1 else offsets} if offsets else {}),
        "parameters": {
            "names": list(f.names),
            "values": list(f.values),
            "covariance": [list(row) for row in f.covariance],
        },
    }


def _fitted_from_json(c: Any, rd: _Reader, where: str) -> Fitted | None:
    from tactloc.localize.result import Fitted

    p = c.get("parameters") if isinstance(c, dict) else None
    if p is None:
        return None
    w = f"{where}parameters."
    names = p.get("names") if isinstance(p, dict) else None
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise rd.error(f"`{w}names` must be a list of parameter names")
    values = rd.numbers(p, "values", w)
    cov = p.get("covariance")
    if (
        len(values) != len(names)
        or not isinstance(cov, list)
        or len(cov) != len(names)
        or not all(isinstance(r, list) and len(r) == len(names) for r in cov)
    ):
        raise rd.error(
            f"`{w}values` and `{w}covariance` must be {len(names)} numbers and "
            f"{len(names)}x{len(names)}, one per name"
        )
    rows = tuple(tuple(math.inf if x is None else float(x) for x in r) for r in cov)
    return Fitted(tuple(names), tuple(values), rows)


def _last_to_json(loc: Localization) -> dict[str, Any]:
    last = loc.last
    if last is None:
        return {}
    return {
        "last_reading": {
            "t_ns": last.t_ns,
            "u": list(last.u),
            "angle": list(last.angle),
            "u_rate": list(last.u_rate),
            "angle_rate": list(last.angle_rate),
            **({"u_variance": list(last.u_variance)} if last.u_variance else {}),
            **({"angle_variance": list(last.angle_variance)} if last.angle_variance else {}),
        }
    }


def _last_from_json(doc: Any, rd: _Reader) -> LastReading | None:
    from tactloc.localize.result import LastReading

    last = doc.get("last_reading")
    if last is None:
        return None
    w = "last_reading."
    return LastReading(
        t_ns=rd.integer(last, "t_ns", w),
        u=rd.numbers(last, "u", w),
        angle=rd.numbers(last, "angle", w),
        u_rate=rd.numbers(last, "u_rate", w),
        angle_rate=rd.numbers(last, "angle_rate", w),
        u_variance=rd.numbers(last, "u_variance", w) if "u_variance" in last else (),
        angle_variance=rd.numbers(last, "angle_variance", w) if "angle_variance" in last else (),
    )


def _candidate_to_json(c: Candidate) -> dict[str, Any]:
    return {
        "residual": c.residual,
        "chi2": c.chi2,
        "dof": c.dof,
        "feasible": c.feasible,
        **({"reason": c.reason} if c.reason else {}),
        **({"covariance": [list(r) for r in c.covariance]} if c.covariance else {}),
        "object_angular_velocity": c.object_angular_velocity,
        "object_angular_velocity_stderr": c.object_angular_velocity_stderr,
        **({"overlaps": list(c.overlaps)} if c.overlaps else {}),
        **({"outliers": {"count": len(c.outliers), "t": list(c.outliers)}} if c.outliers else {}),
        **(
            {"noise_correlation_time": c.noise_correlation_time}
            if c.noise_correlation_time > 0
            else {}
        ),
        **({"noise_like": False} if not c.noise_like else {}),
        **(
            {
                "family": {
                    "dimension": c.family.dimension,
                    "ends": [list(e) for e in c.family.ends] if c.family.ends else None,
                }
            }
            if c.family is not None
            else {}
        ),
        **_fitted_to_json(c),
        "contacts": [
            {
                "finger": k.finger,
                "radius": k.radius,
                "s_start": k.s_start,
                "s_end": k.s_end,
                "sigma_s": k.sigma_s,
                "point_start": list(k.point_start),
                "point_end": list(k.point_end),
                **(
                    {
                        "s_start_range": list(k.s_start_range),
                        "s_end_range": list(k.s_end_range or ()),
                    }
                    if k.s_start_range is not None
                    else {}
                ),
                **(
                    {"radius_fitted": k.radius_fitted, "radius_sigma": k.radius_sigma}
                    if k.radius_fitted is not None
                    else {}
                ),
                **(
                    {"latency": k.latency, "latency_sigma": k.latency_sigma}
                    if k.latency is not None
                    else {}
                ),
                **(
                    {"u_gain": k.u_gain, "u_gain_sigma": k.u_gain_sigma}
                    if k.u_gain is not None
                    else {}
                ),
            }
            for k in c.contacts
        ],
    }


class _Reader:
    """Typed field access on a result document, with errors that name the field."""

    def __init__(self, source: str, kind: str) -> None:
        self.source = source
        self.kind = kind

    def error(self, what: str) -> Exception:
        from tactloc.errors import ResultError

        return ResultError(f"{self.source}: {what}")

    def get(self, doc: Any, key: str, where: str = "") -> Any:
        if not isinstance(doc, dict) or key not in doc:
            raise self.error(f"the {self.kind} lacks the field `{where}{key}`")
        return doc[key]

    def number(self, doc: Any, key: str, where: str = "", null: float = math.nan) -> float:
        value = doc.get(key) if isinstance(doc, dict) else None
        if isinstance(doc, dict) and key in doc and value is None:
            return null  # non-finite numbers are written as null
        value = self.get(doc, key, where)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"field `{where}{key}` = {value!r} must be a number")
        return float(value)

    def integer(self, doc: Any, key: str, where: str = "") -> int:
        value = self.get(doc, key, where)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"field `{where}{key}` = {value!r} must be an integer")
        return value

    def pair(self, doc: Any, key: str, where: str = "") -> tuple[float, float]:
        value = self.get(doc, key, where)
        if (
            not isinstance(value, list)
            or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        ):
            raise self.error(f"field `{where}{key}` = {value!r} must be a pair of numbers")
        return float(value[0]), float(value[1])

    def numbers(self, doc: Any, key: str, where: str = "") -> tuple[float, ...]:
        value = self.items(doc, key, where)
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            raise self.error(f"field `{where}{key}` must be a list of numbers")
        return tuple(float(x) for x in value)

    def items(self, doc: Any, key: str, where: str = "") -> list[Any]:
        value = self.get(doc, key, where)
        if not isinstance(value, list):
            raise self.error(f"field `{where}{key}` must be a list")
        return value


def _check_kind(doc: Any, source: str, kind: str, supported: int) -> None:
    from tactloc.errors import ResultError

    if not isinstance(doc, dict) or doc.get("kind") != kind:
        got = doc.get("kind") if isinstance(doc, dict) else type(doc).__name__
        raise ResultError(
            f"{source}: expected a {kind.replace('_', ' ')} (kind: {kind}), not {got!r}"
        )
    if doc.get("format", 1) != supported:
        raise ResultError(
            f"{source}: {kind.replace('_', ' ')} format {doc.get('format')!r} is not supported "
            f"({supported} is)"
        )


def _covariance(
    cov: Any, rd: _Reader, where: str
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    if cov is None:
        return None
    if not isinstance(cov, list) or len(cov) != 2:
        raise rd.error(f"field `{where}covariance` = {cov!r} must be a 2x2 matrix")

    def row(r: Any) -> tuple[float, float]:
        # an unbounded covariance (a continuum's) is written as null: read back as inf
        r = [math.inf if v is None else v for v in r] if isinstance(r, list) else r
        return rd.pair({"covariance": r}, "covariance", where)

    return row(cov[0]), row(cov[1])


def _family(doc: Any, rd: _Reader, where: str) -> Family | None:
    from tactloc.localize.result import Family

    if doc is None:
        return None
    if not isinstance(doc, dict) or doc.get("dimension") not in (1, 2):
        raise rd.error(
            f"field `{where}family` = {doc!r} must be {{dimension: 1 or 2, ends: [[s, sigma], "
            "[s, sigma]] or null}"
        )
    ends = doc.get("ends")
    if ends is None:
        return Family(int(doc["dimension"]))
    if not isinstance(ends, list) or len(ends) != 2:
        raise rd.error(f"field `{where}family.ends` = {ends!r} must be two pairs [s, sigma]")
    return Family(
        int(doc["dimension"]),
        (
            rd.pair({"ends": ends[0]}, "ends", where + "family."),
            rd.pair({"ends": ends[1]}, "ends", where + "family."),
        ),
    )


def localization_from_json(doc: Any, source: str) -> LocalizationReport:
    """A ``kind: localization`` document as a typed report (without the runtime fields).

    Raises
    ------
    ResultError
        When it is not a localization, has another format, or lacks or
        mistypes a field (the message names it).
    """
    from tactloc.localize.noise import Noise
    from tactloc.localize.result import Candidate, Contact, Localization
    from tactloc.reports import LocalizationReport

    _check_kind(doc, source, "localization", LOCALIZATION_FORMAT)
    rd = _Reader(source, "localization")
    for key in ("shape_sha256", "fingers", "candidates", "t_ref_ns", "t_end"):
        rd.get(doc, key)
    cands = []
    for i, c in enumerate(rd.items(doc, "candidates")):
        w = f"candidates[{i}]."
        contacts = []
        for j, k in enumerate(rd.items(c, "contacts", w)):
            wk = f"{w}contacts[{j}]."
            start_range = k.get("s_start_range") if isinstance(k, dict) else None
            end_range = k.get("s_end_range") if isinstance(k, dict) else None
            contacts.append(
                Contact(
                    finger=rd.integer(k, "finger", wk),
                    radius=rd.number(k, "radius", wk),
                    s_start=rd.number(k, "s_start", wk),
                    s_end=rd.number(k, "s_end", wk),
                    sigma_s=rd.number(k, "sigma_s", wk, null=math.inf),
                    point_start=rd.pair(k, "point_start", wk),
                    point_end=rd.pair(k, "point_end", wk),
                    s_start_range=rd.pair(k, "s_start_range", wk) if start_range else None,
                    s_end_range=rd.pair(k, "s_end_range", wk) if end_range else None,
                    **{
                        key: rd.number(k, key, wk)
                        if isinstance(k, dict) and k.get(key) is not None
                        else None
                        for key in (
                            "radius_fitted",
                            "radius_sigma",
                            "latency",
                            "latency_sigma",
                            "u_gain",
                            "u_gain_sigma",
                        )
                    },
                )
            )
        cov = c.get("covariance") if isinstance(c, dict) else None
        cands.append(
            Candidate(
                residual=rd.number(c, "residual", w),
                chi2=rd.number(c, "chi2", w),
                dof=rd.integer(c, "dof", w),
                feasible=bool(c.get("feasible", True)),
                contacts=tuple(contacts),
                reason=c.get("reason"),
                covariance=_covariance(cov, rd, w),
                object_angular_velocity=float(c.get("object_angular_velocity") or 0.0),
                object_angular_velocity_stderr=float(
                    c.get("object_angular_velocity_stderr") or 0.0
                ),
                overlaps=tuple(int(j) for j in c.get("overlaps", ())),
                family=_family(c.get("family"), rd, w),
                noise_correlation_time=float(c.get("noise_correlation_time") or 0.0),
                noise_like=c.get("noise_like", True) is not False,
                outliers=tuple(
                    float(t)
                    for t in (c.get("outliers") or {}).get("t", ())
                    if isinstance(c.get("outliers"), dict)
                ),
                fitted=_fitted_from_json(c, rd, w),
            )
        )
    if not cands:
        raise rd.error("the localization has no candidates")
    noise = doc.get("noise") if isinstance(doc.get("noise"), dict) else {}
    prior = doc.get("radius_prior") if isinstance(doc.get("radius_prior"), dict) else {}
    lag = doc.get("latency_prior") if isinstance(doc.get("latency_prior"), dict) else {}
    gain = doc.get("u_gain_prior") if isinstance(doc.get("u_gain_prior"), dict) else {}
    loc = Localization(
        fingers=rd.integer(doc, "fingers"),
        object_free=bool(doc.get("object_free", True)),
        t_ref_ns=rd.integer(doc, "t_ref_ns"),
        t_start=float(doc.get("t_start") or 0.0),
        t_end=rd.number(doc, "t_end"),
        readings=int(doc.get("readings") or 0),
        method=str(doc.get("method", "search")),
        noise=Noise(
            float(noise.get("u") or 0.0),
            float(noise.get("angle") or 0.0),
            str(noise.get("source", "default")),
        ),
        candidates=tuple(cands),
        consistent_until=doc.get("consistent_until"),
        radius_sigma=tuple(float(x) for x in prior.get("sigma", ())),
        radius_sigma_source=str(prior.get("source", "none")),
        latency=tuple(float(x) for x in lag.get("mean", ())),
        latency_sigma=tuple(float(x) for x in lag.get("sigma", ())),
        latency_source=str(lag.get("source", "none")),
        gain_sigma=tuple(float(x) for x in gain.get("sigma", ())),
        gain_source=str(gain.get("source", "none")),
        rolled=rd.numbers(doc, "rolled") if "rolled" in doc else (),
        last=_last_from_json(doc, rd),
    )
    return LocalizationReport(
        log=str(doc.get("log", "")),
        shape=str(doc.get("shape", "")),
        shape_sha256=str(rd.get(doc, "shape_sha256")),
        perimeter=float(doc.get("perimeter") or math.nan),
        result=loc,
        notes=tuple(str(n) for n in doc.get("notes", ())),
    )


def read_localization(source: str, text: str) -> LocalizationReport:
    """Parse and check a ``kind: localization`` JSON document (file text or stdin)."""
    return localization_from_json(json_document(text, source), source)


def read_plan(source: str, text: str) -> PlanReport:
    """Parse and check a ``kind: grasp_plan`` JSON document (file text or stdin)."""
    return plan_from_json(json_document(text, source), source)


def plan_to_json(report: PlanReport) -> dict[str, Any]:
    """The ``kind: grasp_plan`` document (``docs/results.md``)."""
    import numpy as np

    pl = report.plan
    p = report.perimeter

    def wrap(x: Any) -> list[float]:
        return [float(v) for v in np.mod(np.asarray(x), p)]

    q = pl.grasp
    return {
        "kind": "grasp_plan",
        "format": PLAN_FORMAT,
        "shape": report.shape,
        "shape_sha256": report.shape_sha256,
        "friction": pl.friction,
        "object_angular_velocity": pl.object_angular_velocity,
        "assumes": "constant object angular velocity",
        "duration": pl.duration,
        "max_omega": pl.max_omega,
        "ambiguous": report.ambiguous,
        "t_ref_ns": report.t_ref_ns,
        "t_start": report.t_start,
        "start": [{"finger": f, "s": s} for f, s in pl.start],
        **(
            {"start_covariance": [list(r) for r in report.start_covariance]}
            if report.start_covariance is not None
            else {}
        ),
        **(
            {"start_localization": localization_to_json(report.start_localization)}
            if report.start_localization is not None
            else {}
        ),
        **({"notes": list(report.notes)} if report.notes else {}),
        "targets": [
            {"finger": t.finger, "s": t.s, "point": list(t.point), "ds_domega_B": t.ds_domega_b}
            for t in pl.targets
        ],
        "grasp": {
            "margin": q.margin,
            "tolerance_s": q.tolerance_s,
            "stability": q.stability,
            "width": q.width,
        },
        "controls": [
            {
                "finger": c.finger,
                "radius": c.radius,
                "t": c.t.tolist(),
                "omega": c.omega.tolist(),
                "s": wrap(c.s),
                "centre": c.centre.tolist(),
            }
            for c in pl.controls
        ],
        "alternatives": list(pl.alternatives),
    }


def plan_from_json(doc: Any, source: str) -> PlanReport:
    """A ``kind: grasp_plan`` document as a typed report.

    The controls' ``s`` come back wrapped to [0, P) (as written), the grasp's
    ``angles`` as NaN (not written).

    Raises
    ------
    ResultError
        When it is not a plan, has another format, or lacks or mistypes a field.
    """
    import numpy as np

    from tactloc.grasp.antipodal import GraspQuality
    from tactloc.grasp.plan import FingerControl, GraspPlan, GraspTarget
    from tactloc.reports import PlanReport

    _check_kind(doc, source, "grasp_plan", PLAN_FORMAT)
    rd = _Reader(source, "grasp plan")
    targets = []
    for i, t in enumerate(rd.items(doc, "targets")):
        w = f"targets[{i}]."
        targets.append(
            GraspTarget(
                rd.integer(t, "finger", w),
                rd.number(t, "s", w),
                rd.pair(t, "point", w),
                rd.number(t, "ds_domega_B", w),
            )
        )
    controls = []
    for i, c in enumerate(rd.items(doc, "controls")):
        w = f"controls[{i}]."
        arrays = []
        for key in ("t", "omega", "s", "centre"):
            try:
                arrays.append(np.asarray(rd.items(c, key, w), dtype=float))
            except (TypeError, ValueError):
                raise rd.error(f"field `{w}{key}` must be a list of numbers") from None
        controls.append(
            FingerControl(rd.integer(c, "finger", w), rd.number(c, "radius", w), *arrays)
        )
    if len(targets) != 2 or len(controls) != 2:
        raise rd.error("a grasp plan has two targets and two controls")
    g = rd.get(doc, "grasp")
    start = rd.items(doc, "start")
    plan = GraspPlan(
        friction=rd.number(doc, "friction"),
        object_angular_velocity=rd.number(doc, "object_angular_velocity"),
        duration=rd.number(doc, "duration"),
        max_omega=rd.number(doc, "max_omega"),
        start=tuple(
            (rd.integer(x, "finger", f"start[{i}]."), rd.number(x, "s", f"start[{i}]."))
            for i, x in enumerate(start)
        ),  # type: ignore[arg-type]
        targets=(targets[0], targets[1]),
        grasp=GraspQuality(
            rd.number(g, "margin", "grasp."),
            rd.number(g, "tolerance_s", "grasp."),
            rd.number(g, "stability", "grasp."),
            rd.number(g, "width", "grasp."),
            (math.nan, math.nan),
        ),
        controls=(controls[0], controls[1]),
        alternatives=tuple(doc.get("alternatives", ())),
    )
    return PlanReport(
        shape=str(doc.get("shape", "")),
        shape_sha256=str(rd.get(doc, "shape_sha256")),
        perimeter=math.nan,
        plan=plan,
        t_ref_ns=int(doc.get("t_ref_ns", 0)),
        t_start=float(doc.get("t_start", 0.0)),
        ambiguous=bool(doc.get("ambiguous", False)),
        start_covariance=_covariance(doc.get("start_covariance"), rd, "start_"),
        start_localization=(
            localization_from_json(doc["start_localization"], f"{source}: start_localization")
            if isinstance(doc.get("start_localization"), dict)
            else None
        ),
        notes=tuple(str(n) for n in doc.get("notes", ())),
    )


def shape_to_json(shape: Shape, features: Features) -> dict[str, Any]:
    """The ``kind: shape`` document (``tactloc shape check --json``)."""
    f = features
    return {
        "kind": "shape",
        "name": shape.name,
        "type": shape.curve.kind,
        "file": shape.source,
        "sha256": shape.sha256,
        "perimeter": f.perimeter,
        "curvature_min": f.curvature_min,
        "curvature_max": f.curvature_max,
        "min_concave_radius": f.min_concave_radius,
        "max_finger_radius": f.max_finger_radius,
        "inflections": f.inflections.tolist(),
        "vertices": f.vertices.tolist(),
        "edges": [{"s": [a, b]} for a, b in f.edges],
        "arcs": [{"s": [a, b], "curvature": k} for a, b, k in f.arcs],
        "curvature_jumps": [{"s": s, "from": k0, "to": k1} for s, k0, k1 in f.curvature_jumps],
    }


def log_info_to_json(log: TactileLog) -> dict[str, Any]:
    """The ``kind: log_info`` document (``tactloc info --json``)."""
    listing = []
    for topic, count, first, last in log.topics:
        span = (last - first) / 1e9
        rate = (count - 1) / span if count > 1 and span > 0 else None
        listing.append({"topic": topic, "messages": count, "rate_hz": rate})
    return {
        "kind": "log_info",
        "log": log.source,
        "fingers": log.setup.fingers,
        "finger_radius": list(log.setup.radii),
        "object_free": log.setup.object_free,
        "shape": log.setup.shape,
        "t_ref_ns": log.t_ref_ns,
        "duration": (log.t_end_ns - log.t_ref_ns) / 1e9,
        "topics": listing,
        "metadata": dict(log.setup.metadata),
        "ground_truth": log.ground_truth is not None,
        "notes": list(log.notes),
        "read": "messages",
    }


def antipodal_to_json(
    shape: str,
    shape_sha256: str,
    perimeter: float,
    friction: float,
    pairs: Sequence[AntipodalPair],
) -> dict[str, Any]:
    """The ``kind: antipodal`` document (``tactloc antipodal --json``)."""
    items = []
    for pp in pairs:
        q = pp.quality
        item: dict[str, Any] = {
            "s": list(pp.s),
            "points": [list(pp.points[0]), list(pp.points[1])],
            "width": q.width,
            "margin": q.margin,
            "tolerance_s": q.tolerance_s,
            "stability": q.stability,
        }
        if pp.s_range is not None:
            item["s_range"] = [list(pp.s_range[0]), list(pp.s_range[1])]
        items.append(item)
    return {
        "kind": "antipodal",
        "shape": shape,
        "shape_sha256": shape_sha256,
        "perimeter": perimeter,
        "friction": friction,
        "pairs": items,
    }


def advised_rolls(doc: Any, source: str) -> AdvisedRolls:
    """The advice of a ``next_roll`` document or of a localization's ``advice`` block.

    Raises
    ------
    ResultError
        When a field the figure needs is missing or mistyped (the message names it).
    """
    from tactloc.reports import AdvisedRolls

    block = doc.get("advice", doc) if isinstance(doc, dict) else doc
    rd = _Reader(source, "next roll advice")
    ends = tuple(
        rd.numbers(c, "s_end", f"candidates[{i}].")
        for i, c in enumerate(rd.items(block, "candidates"))
    )
    best = block.get("best") if isinstance(block, dict) else None
    rolls: list[tuple[int, float]] = []
    if isinstance(best, dict):
        for j, r in enumerate(rd.items(best, "rolls", "best.")):
            sign = -1.0 if isinstance(r, dict) and r.get("direction") == "backward" else 1.0
            rolls.append((rd.integer(r, "finger", f"best.rolls[{j}]."),
                          sign * rd.number(r, "length_m", f"best.rolls[{j}].")))  # fmt: skip
    return AdvisedRolls(ends, tuple(rolls), str(block.get("summary", "")))


def recognition_to_json(rec: Recognition) -> dict[str, Any]:
    """The ``kind: recognition`` document (``docs/results.md``).

    A shape's ``reason`` is the library's message; ``_parameters`` (the
    parameters it names) lets the command line write them as its flags, and is
    removed there.
    """

    shapes = []
    for f in rec.shapes:
        entry: dict[str, Any] = {
            "shape": f.name,
            "source": f.source,
            "shape_sha256": f.sha256,
            "flipped": f.flipped,
            "status": f.status,
        }
        if f.report is not None:
            loc = f.report.result
            feasible = [c for c in loc.candidates if c.feasible] or list(loc.candidates)
            best = feasible[0]
            entry.update(
                score=f.score,
                chi2=best.chi2,
                dof=best.dof,
                candidates=len(feasible),
                ambiguous=loc.ambiguous,
                best={
                    "s_end": [k.s_end for k in sorted(best.contacts, key=lambda k: k.finger)],
                    "sigma_s": [
                        k.sigma_s if math.isfinite(k.sigma_s) else None
                        for k in sorted(best.contacts, key=lambda k: k.finger)
                    ],
                },
                localization=localization_to_json(f.report),
            )
        else:
            entry.update(reason=f.reason, exit_status=f.exit_status, _parameters=list(f.parameters))
        shapes.append(entry)
    return {
        "kind": "recognition",
        "format": RECOGNITION_FORMAT,
        "log": rec.log,
        "recognized": rec.recognized.name if rec.recognized is not None else None,
        "flipped": rec.recognized.flipped if rec.recognized is not None else None,
        "fitting": [f.name for f in rec.fitting],
        "shapes": shapes,
        "duplicates": [{"shape": a, "same_as": b} for a, b in rec.duplicates],
        "similar": [{"shapes": [a, b], "scale": s} for a, b, s in rec.similar],
        **(
            {"advice": advice_block(rec.advice, [f.name for f in rec.fitting])}
            if rec.advice is not None
            else {}
        ),
        "notes": list(rec.notes),
    }
