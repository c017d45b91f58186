"""Foxglove-viewable MCAP for localizations and grasp plans (``--format mcap``).

Each writer takes a typed report (:mod:`tactloc.reports`) and writes the JSON
result on its own channel, a ``foxglove.SceneUpdate`` scene (outline,
candidates or targets, moving disks) and, for a localization whose log has
finger positions, the object's ``foxglove.FrameTransform``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tactloc.reports import LocalizationReport, PlanReport

__all__ = ["write_localization_mcap", "write_plan_mcap"]

#: Colours of finger 0 and finger 1 (RGB, 0..1).
FINGER_COLORS = [(0.9, 0.2, 0.2), (0.2, 0.4, 0.95)]


def write_localization_mcap(
    report: LocalizationReport, output: str | Path | None, with_input: bool = False
) -> None:
    """The localization as MCAP: the JSON result, a Foxglove scene over the recording and,
    when the log has finger positions, the object's frame transform; optionally the input."""
    from tactloc.io.foxglove import (
        SCENE_TOPIC,
        TRANSFORM_TOPIC,
        McapOutput,
        Scene,
        foxglove_schema,
        frame_transform,
        scene_update,
    )
    from tactloc.io.output import atomic_output, dumps
    from tactloc.io.results import localization_to_json
    from tactloc.views import motion_view, outline_points, segment_points

    if report.profile is None or report.log_data is None or report.readings is None:
        raise ValueError("write_localization_mcap needs a report computed in this process")
    doc = localization_to_json(report)
    prof = report.profile
    loc = report.result
    t0 = int(doc["t_ref_ns"] + round(doc["t_start"] * 1e9))
    t1 = int(doc["t_ref_ns"] + round(doc["t_end"] * 1e9))
    scene_schema = foxglove_schema("SceneUpdate")
    tf_schema = foxglove_schema("FrameTransform")
    colors = FINGER_COLORS
    with atomic_output(output, binary=True) as fh:
        out = McapOutput(fh)
        if with_input:
            out.copy_input(report.log)
        result_schema = {
            "type": "object",
            "title": "tactloc.localization",
            "properties": {"kind": {"type": "string"}},
            "required": ["kind"],
        }
        out.message("/tactloc/localization", "tactloc.localization", result_schema, t1, dumps(doc))
        static = [
            Scene("outline", t0).line(
                outline_points(prof), (0.85, 0.85, 0.85, 1.0), 0.0008, loop=True
            )
        ]
        for rank, cand in enumerate(loc.candidates):
            sc = Scene(f"candidate/{rank + 1}", t0)
            alpha = 1.0 if rank == 0 else 0.3
            for k in cand.contacts:
                rgb = colors[k.finger % 2]
                seg = segment_points(prof, k.s_start, k.s_end)
                sc.line(seg, (*rgb, alpha), 0.003 if rank == 0 else 0.0015)
                sc.sphere(seg[0], (*rgb, alpha), 0.003).sphere(seg[-1], (*rgb, alpha), 0.004)
                sc.text(seg[-1], f"#{rank + 1} chi2 {cand.chi2:.1f}", (1, 1, 1, alpha))
            static.append(sc)
        out.message(SCENE_TOPIC, "foxglove.SceneUpdate", scene_schema, t0, scene_update(static))
        view = motion_view(prof, report.log_data, report.readings, loc)
        circle = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
        for j, t in enumerate(view.t_ns):
            sc = Scene("contacts", int(t))
            for f in range(view.contacts.shape[0]):
                rgb = colors[f % 2]
                c = view.centres[f, j]
                r = view.radii[f]
                sc.sphere(view.contacts[f, j], (*rgb, 1.0), 0.004)
                sc.line(
                    np.column_stack([c[0] + r * np.cos(circle), c[1] + r * np.sin(circle)]),
                    (*rgb, 0.8),
                    0.001,
                    loop=True,
                )
            out.message(
                SCENE_TOPIC, "foxglove.SceneUpdate", scene_schema, int(t), scene_update([sc])
            )
        for t, (x, y, th) in zip(view.pose_t_ns, view.pose, strict=True):
            out.message(
                TRANSFORM_TOPIC,
                "foxglove.FrameTransform",
                tf_schema,
                int(t),
                frame_transform(int(t), (x, y), th),
            )
        out.finish()


def write_plan_mcap(report: PlanReport, output: str | Path | None) -> None:
    """The plan on ``/tactloc/grasp_plan``, its controls on ``/tactloc/controls/finger{i}`` and a
    Foxglove scene on ``/tactloc/scene`` (outline, targets, chord, rolling paths, moving disks).

    Drawn on the report's own profile (the plan's resolution).
    """
    from tactloc.io.foxglove import SCENE_TOPIC, McapOutput, Scene, foxglove_schema, scene_update
    from tactloc.io.output import atomic_output, dumps
    from tactloc.io.results import plan_to_json
    from tactloc.views import VIEW_RATE_HZ, outline_points

    if report.profile is None:
        raise ValueError("write_plan_mcap needs a report computed in this process")
    doc = plan_to_json(report)
    prof = report.profile
    t0 = int(doc.get("t_ref_ns", 0) + round(doc.get("t_start", 0.0) * 1e9))
    scene_schema = foxglove_schema("SceneUpdate")
    plan_schema = {
        "type": "object",
        "title": "tactloc.grasp_plan",
        "properties": {"kind": {"type": "string"}},
        "required": ["kind"],
    }
    ctrl_schema = {
        "type": "object",
        "title": "tactloc.FingerControl",
        "properties": {
            "timestamp": {"type": "object"},
            "omega": {"type": "number"},
            "s": {"type": "number"},
        },
        "required": ["timestamp", "omega", "s"],
    }
    colors = FINGER_COLORS
    with atomic_output(output, binary=True) as fh:
        out = McapOutput(fh)
        out.message("/tactloc/grasp_plan", "tactloc.grasp_plan", plan_schema, t0, dumps(doc))
        for c in doc["controls"]:
            topic = f"/tactloc/controls/finger{c['finger']}"
            for tt, om, s in zip(c["t"], c["omega"], c["s"], strict=True):
                t = t0 + round(tt * 1e9)
                body = {"timestamp": {"sec": t // 10**9, "nsec": t % 10**9}, "omega": om, "s": s}
                out.message(topic, "tactloc.FingerControl", ctrl_schema, t, body)
        static = Scene("plan", t0).line(
            outline_points(prof), (0.85, 0.85, 0.85, 1.0), 0.0008, loop=True
        )
        tp = np.array([tg["point"] for tg in sorted(doc["targets"], key=lambda x: x["finger"])])
        static.line(tp, (0.2, 0.8, 0.3, 1.0), 0.0015)
        for tg in doc["targets"]:
            static.sphere(tg["point"], (0.2, 0.8, 0.3, 1.0), 0.005)
            static.text(tg["point"], f"target {tg['finger']}")
        for c in doc["controls"]:
            rgb = colors[c["finger"] % 2]
            s = np.unwrap(np.asarray(c["s"]), period=prof.perimeter)
            static.line(prof.point(s), (*rgb, 1.0), 0.003)
            static.line(np.asarray(c["centre"]), (*rgb, 0.5), 0.001)
        out.message(SCENE_TOPIC, "foxglove.SceneUpdate", scene_schema, t0, scene_update([static]))
        circle = np.linspace(0.0, 2 * np.pi, 48, endpoint=False)
        times = np.asarray(doc["controls"][0]["t"])
        steps = np.unique(
            np.linspace(0, times.size - 1, max(2, int(times[-1] * VIEW_RATE_HZ) + 1)).astype(int)
        )
        for j in steps:  # the disks moving along the plan
            sc = Scene("disks", t0 + round(times[j] * 1e9))
            for c in doc["controls"]:
                rgb = colors[c["finger"] % 2]
                cx, cy = c["centre"][j]
                r = c["radius"]
                sc.line(
                    np.column_stack([cx + r * np.cos(circle), cy + r * np.sin(circle)]),
                    (*rgb, 0.9),
                    0.001,
                    loop=True,
                )
            out.message(
                SCENE_TOPIC, "foxglove.SceneUpdate", scene_schema, sc.t_ns, scene_update([sc])
            )
        out.finish()
