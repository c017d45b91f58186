"""Simulation scenarios (YAML, ``docs/scenario-format.md``) -> ``tactloc.simulate.Scenario``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from tactloc.errors import ScenarioError, TactlocError
from tactloc.io.fields import Fields
from tactloc.io.files import read_text
from tactloc.io.shape_file import safe_yaml_load
from tactloc.kinematics.rolling import PiecewiseLinear
from tactloc.simulate import FingerMotion, Scenario, SensorErrors

__all__ = [
    "SCENARIO_OPTIONS",
    "ScenarioSpec",
    "load_scenario",
    "scenario_from_mapping",
    "with_options",
]

#: Largest scenario file read (a scenario is a few lines; bounds memory).
MAX_SCENARIO_BYTES = 4 * 1024 * 1024

_TOP = {
    "shape",
    "duration",
    "object",
    "fingers",
    "rates",
    "noise",
    "jitter",
    "wrap_angles",
    "seed",
    "errors",
}
_ERRORS = {
    "radius",
    "latency",
    "u_gain",
    "u_drift",
    "correlation_time",
    "spikes",
    "stated_noise",
}
_FINGER = {
    "radius",
    "start",
    "omega",
    "angle",
    "radius_sigma",
    "contact_latency",
    "contact_latency_sigma",
}
_OBJECT = {"free", "omega"}
_RATES = {"contact", "angle", "position", "truth"}
_NOISE = {"u", "angle"}


class ScenarioSpec:
    """A scenario document before the shape is known: ``build(perimeter)`` makes the Scenario.

    Start contacts may be given as a fraction of the perimeter, so the
    perimeter is needed to build the :class:`~tactloc.simulate.Scenario`.
    """

    def __init__(self, doc: dict[str, Any], source: str) -> None:
        self.doc = doc
        self.source = source
        self.fields = Fields(source, ScenarioError)

    @property
    def shape(self) -> str | None:
        """The shape path named in the document (relative to it), if any."""
        shape = self.doc.get("shape")
        if shape is None:
            return None
        if not isinstance(shape, str):
            raise self.error("shape", shape, "must be a path to a shape file")
        base = Path(self.source).parent if self.source != "<options>" else Path(".")
        return str(base / shape)

    def error(self, field: str, value: Any, what: str) -> TactlocError:
        return self.fields.error(field, value, what)

    def _number(
        self, field: str, value: Any, minimum: float | None = None, strict: bool = False
    ) -> float:
        return self.fields.number(field, value, minimum, strict)

    def _profile(self, field: str, value: Any) -> PiecewiseLinear:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return PiecewiseLinear.constant(self._number(field, value))
        if not isinstance(value, list) or not value:
            raise self.error(field, value, "must be a number (rad/s) or a list of [t, omega] pairs")
        pts = []
        for i, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 2:
                raise self.error(f"{field}[{i}]", p, "must be a pair [t, omega]")
            pts.append(
                (self._number(f"{field}[{i}]", p[0], 0.0), self._number(f"{field}[{i}]", p[1]))
            )
        t = np.array([p[0] for p in pts])
        if np.any(np.diff(t) <= 0):
            raise self.error(field, value, "times must be strictly increasing")
        return PiecewiseLinear(t, np.array([p[1] for p in pts]))

    def _mapping(self, field: str, value: Any, allowed: set[str]) -> dict[str, Any]:
        return self.fields.mapping(field, value, allowed)

    def build(self, perimeter: float, shape_name: str | None = None) -> Scenario:
        """The :class:`~tactloc.simulate.Scenario` on an outline of this perimeter."""
        d = self.doc
        self.fields.unknown(d, _TOP)
        if "duration" not in d:
            raise ScenarioError(f"{self.source}: missing field `duration` (seconds)")
        duration = self._number("duration", d["duration"], 0.0, strict=True)
        obj = self._mapping("object", d.get("object", {}), _OBJECT)
        free = self.fields.flag("object.free", obj.get("free", False))
        object_omega = self._profile("object.omega", obj.get("omega", 0.0))
        fingers_doc = d.get("fingers")
        if not isinstance(fingers_doc, list) or not 1 <= len(fingers_doc) <= 2:
            raise self.error("fingers", fingers_doc, "must be a list of 1 or 2 fingers")
        fingers = []
        for i, fd in enumerate(fingers_doc):
            f = self._mapping(f"fingers[{i}]", fd, _FINGER)
            self.fields.require(f"fingers[{i}]", f, ("radius", "start", "omega"))
            radius = self._number(f"fingers[{i}].radius", f["radius"], 0.0, strict=True)
            start = f["start"]
            if isinstance(start, dict):
                start = self._mapping(f"fingers[{i}].start", start, {"fraction"})
                if "fraction" not in start:
                    raise self.error(f"fingers[{i}].start", start, "give {fraction: x}")
                s0 = self._number(f"fingers[{i}].start.fraction", start["fraction"]) * perimeter
            else:
                s0 = self._number(f"fingers[{i}].start", start)
            fingers.append(
                FingerMotion(
                    radius=radius,
                    start_s=s0,
                    omega=self._profile(f"fingers[{i}].omega", f["omega"]),
                    start_angle=self._number(f"fingers[{i}].angle", f.get("angle", 0.0)),
                    radius_sigma=self._number(f"fingers[{i}].radius_sigma", f["radius_sigma"], 0.0)
                    if "radius_sigma" in f
                    else None,
                    contact_latency=self._number(
                        f"fingers[{i}].contact_latency", f["contact_latency"]
                    )
                    if "contact_latency" in f
                    else None,
                    contact_latency_sigma=self._number(
                        f"fingers[{i}].contact_latency_sigma", f["contact_latency_sigma"], 0.0
                    )
                    if "contact_latency_sigma" in f
                    else None,
                )
            )
        rates = self._mapping("rates", d.get("rates", {}), _RATES)
        noise = self._mapping("noise", d.get("noise", {}), _NOISE)
        seed = d.get("seed", 0)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            raise self.error("seed", seed, "must be an integer >= 0")
        wrap = d.get("wrap_angles", False)
        if not isinstance(wrap, bool):
            raise self.error("wrap_angles", wrap, "must be true or false")
        return Scenario(
            fingers=tuple(fingers),
            duration=duration,
            object_omega=object_omega,
            object_free=free,
            contact_rate=self._number("rates.contact", rates.get("contact", 100.0), 0.0, True),
            angle_rate=self._number("rates.angle", rates.get("angle", 250.0), 0.0, True),
            position_rate=self._number("rates.position", rates.get("position", 50.0), 0.0, True),
            truth_rate=self._number("rates.truth", rates.get("truth", 100.0), 0.0, True),
            noise_u=self._number("noise.u", noise.get("u", 0.0), 0.0),
            noise_angle=self._number("noise.angle", noise.get("angle", 0.0), 0.0),
            jitter=self._number("jitter", d.get("jitter", 0.0), 0.0),
            wrap_angles=wrap,
            seed=seed,
            shape_name=shape_name,
            errors=self._errors(d.get("errors", {}), len(fingers)),
        )

    def _per_finger(
        self, field: str, value: Any, fingers: int, minimum: float | None
    ) -> tuple[float, ...]:
        values = value if isinstance(value, list) else [value]
        if not 1 <= len(values) <= fingers:
            raise self.error(field, value, f"must be a number or a list of 1 to {fingers} numbers")
        return tuple(self._number(f"{field}", v, minimum) for v in values)

    def _errors(self, doc: Any, fingers: int) -> SensorErrors:
        """The ``errors:`` section: how the recording departs from the model."""
        e = self._mapping("errors", doc, _ERRORS)
        spikes = self._mapping("errors.spikes", e.get("spikes", {}), {"fraction", "size"})
        stated: tuple[float, float] | str | None = "same"
        if "stated_noise" in e:
            sn = e["stated_noise"]
            if sn is None or sn == "none":
                stated = None
            else:
                m = self._mapping("errors.stated_noise", sn, {"u", "angle"})
                stated = (
                    self._number("errors.stated_noise.u", m.get("u", 0.0), 0.0),
                    self._number("errors.stated_noise.angle", m.get("angle", 0.0), 0.0),
                )
        fraction = self._number("errors.spikes.fraction", spikes.get("fraction", 0.0), 0.0)
        if fraction > 1:
            raise self.error("errors.spikes.fraction", fraction, "must be at most 1")
        return SensorErrors(
            radius=self._per_finger("errors.radius", e.get("radius", 0.0), fingers, None),
            latency=self._per_finger("errors.latency", e.get("latency", 0.0), fingers, 0.0),
            u_gain=self._per_finger("errors.u_gain", e.get("u_gain", 0.0), fingers, None),
            u_drift=self._per_finger("errors.u_drift", e.get("u_drift", 0.0), fingers, None),
            correlation_time=self._number(
                "errors.correlation_time", e.get("correlation_time", 0.0), 0.0
            ),
            spike_fraction=fraction,
            spike_size=self._number("errors.spikes.size", spikes.get("size", 0.0), 0.0),
            stated_noise=stated,
        )


def scenario_from_mapping(doc: Any, source: str = "<options>") -> ScenarioSpec:
    """Wrap an already-parsed scenario mapping (e.g. built from CLI options)."""
    if not isinstance(doc, dict):
        raise ScenarioError(f"{source}: a scenario must be a YAML mapping")
    return ScenarioSpec(doc, source)


def load_scenario(path: str | Path) -> ScenarioSpec:
    """Read a scenario YAML file (validated fully by :meth:`ScenarioSpec.build`)."""
    p = Path(path)
    text = read_text(p, "scenario", ScenarioError, MAX_SCENARIO_BYTES)
    return scenario_from_mapping(safe_yaml_load(text, str(p), ScenarioError), str(p))


#: The simulation options (``tactloc simulate`` flags, :func:`tactloc.api.simulate_log`'s
#: ``options``) and what each replaces in a scenario document.
SCENARIO_OPTIONS = (
    "duration",
    "seed",
    "jitter",
    "noise_u",
    "noise_angle",
    "contact_rate",
    "angle_rate",
    "object_omega",
    "radius",
    "start",
    "start_fraction",
    "omega",
)


def with_options(spec: ScenarioSpec, options: dict[str, Any]) -> ScenarioSpec:
    """The scenario with options applied (``None`` values are not given).

    ``duration``, ``seed``, ``jitter`` replace the top-level fields; ``noise_u``,
    ``noise_angle``, ``contact_rate``, ``angle_rate`` one key of ``noise`` or
    ``rates``; ``object_omega`` makes the object free with that constant angular
    velocity; ``radius``, ``start``, ``start_fraction``, ``omega`` are lists with one
    value for every finger or one per finger (fingers are added when the
    scenario has fewer). Errors still name the scenario's source.

    Raises
    ------
    ParameterError
        For an unknown option.
    """
    from tactloc.errors import ParameterError

    unknown = sorted(set(options) - set(SCENARIO_OPTIONS))
    if unknown:
        raise ParameterError(
            f"unknown simulation options {unknown}; valid: {', '.join(SCENARIO_OPTIONS)}",
            parameters=(),
        )
    opts = {k: v for k, v in options.items() if v is not None}
    doc = dict(spec.doc)
    for key in ("duration", "seed", "jitter"):
        if key in opts:
            doc[key] = opts[key]
    nested = {
        "noise": (("noise_u", "u"), ("noise_angle", "angle")),
        "rates": (("contact_rate", "contact"), ("angle_rate", "angle")),
    }
    for section, pairs in nested.items():
        given = {key: opts[opt] for opt, key in pairs if opt in opts}
        if given:
            values = doc.get(section)
            doc[section] = {**(values if isinstance(values, dict) else {}), **given}
    if "object_omega" in opts:
        doc["object"] = {"free": True, "omega": opts["object_omega"]}
    lists = {k: list(opts[k]) for k in ("radius", "start", "start_fraction", "omega") if k in opts}
    if lists:
        have = doc.get("fingers")
        have = have if isinstance(have, list) else []
        n = len(have) if have else max(len(v) for v in lists.values())
        fingers = [dict(f) if isinstance(f, dict) else {} for f in have]
        fingers += [{} for _ in range(n - len(fingers))]
        for i, f in enumerate(fingers):
            for key in ("radius", "start", "omega"):
                if key in lists:
                    f[key] = lists[key][min(i, len(lists[key]) - 1)]
            if "start_fraction" in lists:
                frac = lists["start_fraction"]
                f["start"] = {"fraction": frac[min(i, len(frac) - 1)]}
        doc["fingers"] = fingers
    return ScenarioSpec(doc, spec.source)
